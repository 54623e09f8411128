# The 8-epoch CPU schedule of srcf-uav-cpu_r18_4f_192x512_1e_uav.py: the same model, input,
# batch, optimiser and bf16 autocast as the 1- and 4-epoch configs, cosine decay over 8
# epochs (~2900 iterations on the main job's ~720 training samples), a validation every 4
# epochs (the learning curve within the run: tools/learning_curve.py reads the log).
# Issue #12 allows <= 2 h of training: 8 epochs are 27-41 min of iterations on 2 cores
# (0.55 s each with AMX bf16 units, 0.85 s with avx512_bf16 only) plus two validations.
# Measured (seed 0, test split): 46.22 % mAP, ATE 0.673, AHE 0.254 (4 epochs: 44.54 /
# 0.640 / 0.348); val 13.68 % at epoch 4, 55.82 % at epoch 8 (projects/SRCF_UAV/README.md).
_base_ = ['./srcf-uav-cpu_r18_4f_192x512_4e_uav.py']

max_epochs = 8
val_interval = 4
param_scheduler = [
    dict(type='LinearLR', start_factor=1.0 / 3, by_epoch=False, begin=0,
         end={{_base_.warmup_iters}}),
    dict(type='CosineAnnealingLR', T_max=max_epochs, eta_min_ratio=1e-3, by_epoch=True,
         begin=0, end=max_epochs, convert_to_iter_based=True),
]
train_cfg = dict(max_epochs=max_epochs, val_begin=val_interval, val_interval=val_interval)
