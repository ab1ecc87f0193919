"""Using a policy: scripted players, trained policies from run folders, evaluation, and
recording and drawing episodes."""
