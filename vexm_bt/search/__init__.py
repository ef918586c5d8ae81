"""Visual search (Puja et al., Sec. V, Algorithm 2): an A3C-LSTM policy over mental maps finds the primal object.

Modules, one concept each: ``scene`` (the lab as boxes), ``camera`` (what the head camera
sees), ``starts`` (the failures a search starts from), ``env`` (the gymnasium environment),
``config`` (hyperparameters), ``model`` (the network), ``optim`` (shared RMSProp),
``returns`` (n-step returns and losses), ``worker`` (one actor-learner), ``train``,
``evaluate`` (against random and scan ``baselines``) and ``agent`` (what the tree calls).
"""
