# The long CPU schedule of srcf-uav-cpu_r18_4f_192x512_1e_uav.py: the same model, input,
# batch, optimiser and bf16 autocast, 4 epochs instead of 1 (~1450 iterations on the main
# job's ~720 training samples), cosine decay over the 4 epochs, a validation every 2 epochs
# (the learning curve within the run: tools/learning_curve.py reads them from the log).
# Issue #12 allows <= 2 h of training; 4 epochs are ~13 min of iterations alone on 2
# cores (0.55 s each) plus two validations. Measured (seed 0, benchmark v2's test split):
# 44.54 % mAP, ATE 0.640, AHE 0.348 against the 1-epoch config's 31.42 / 0.787 / 0.446;
# val 12.28 % at epoch 2 (lr still at half), 44.44 % at epoch 4.
_base_ = ['./srcf-uav-cpu_r18_4f_192x512_1e_uav.py']

max_epochs = 4
val_interval = 2
param_scheduler = [
    dict(type='LinearLR', start_factor=1.0 / 3, by_epoch=False, begin=0,
         end={{_base_.warmup_iters}}),
    dict(type='CosineAnnealingLR', T_max=max_epochs, eta_min_ratio=1e-3, by_epoch=True,
         begin=0, end=max_epochs, convert_to_iter_based=True),
]
train_cfg = dict(max_epochs=max_epochs, val_begin=val_interval, val_interval=val_interval)
