"""The paper's experiments: the sweep runner (local pool or Ray), reproduction, reports."""
