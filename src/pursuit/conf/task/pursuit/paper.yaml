defaults:
  - pursuit_paper_config
  - _self_

# pursuit's scenario preset "paper" (src/pursuit/config/presets/paper.toml), with these field
# overrides, e.g. {num_pursuers: 2, num_evaders: 3} or {max_steps: 100}.
overrides: {}
# Multiply observations by pursuit.algos.learner.obs_scale (velocities / v_max, positions /
# arena half-size, readings / L), as pursuit's own learners see them.
scale_obs: true
