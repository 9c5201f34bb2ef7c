"""20BN DNF CE (DNF cross entropy), the paper's Table I.

```
python -m experiments.20bn_ce --config.data_dir=DATA --workdir runs/20bn_ce \
    --config.backbone_weights=resnet50.safetensors
python -m experiments.20bn_ce --config.data_dir=DATA --workdir runs/20bn_ce --mode=predict
python -m experiments.20bn_ce --config.data_dir=DATA --quick      # tiny smoke run, 2 epochs
```

Config: ``configs/20bn_ce.py``; every value can be overridden with ``--config.KEY=VALUE``.
"""

from experiments.twentybn import main

if __name__ == "__main__":
    main("ce")
