"""Learning on *Spot the Difference*: PPO training (:mod:`.train`) and a torch map-pair dataset (:mod:`.torch_data`).

Needs the ``learn`` extra (``pip install 'somgen[learn]'``: torch CPU, stable-baselines3, tensorboard);
:func:`.deps.require` says so in one line when it is missing.
"""
