# SparseBEV / paper V-C optimisation: AdamW lr 2e-4, weight decay 0.01, lr x 0.1 for the
# image backbone and the sampling offsets, gradient clip 35, 500-iteration linear warm-up,
# then cosine to 36 epochs. Total batch 16 (2 GPUs x 8, the dataset config's batch_size).
lr = 2e-4
max_epochs = 36
warmup_iters = 500

optim_wrapper = dict(
    type='OptimWrapper',
    optimizer=dict(type='AdamW', lr=lr, weight_decay=0.01),
    # custom_keys match parameter-name substrings: the backbone and the Linear producing
    # the sampling offsets of spatial-temporal sampling (SpatialTemporalSampling.offset)
    paramwise_cfg=dict(custom_keys={
        'img_backbone': dict(lr_mult=0.1),
        'sampling_offset': dict(lr_mult=0.1),
    }),
    clip_grad=dict(max_norm=35, norm_type=2))

param_scheduler = [
    dict(type='LinearLR', start_factor=1.0 / 3, by_epoch=False, begin=0, end=warmup_iters),
    dict(type='CosineAnnealingLR', T_max=max_epochs, eta_min_ratio=1e-3, by_epoch=True,
         begin=0, end=max_epochs, convert_to_iter_based=True),
]

train_cfg = dict(type='UAVEpochBasedTrainLoop', max_epochs=max_epochs, val_interval=max_epochs)
# mmengine's loops; `fp16=True` (bf16 autocast on a CPU) falls back to fp32 on a CPU that
# would emulate bf16 (--cfg-options test_cfg.fp16=True)
val_cfg = dict(type='UAVValLoop')
test_cfg = dict(type='UAVTestLoop')

# total batch 16 = 2 GPUs x 8: lets `--auto-scale-lr` rescale lr for another total batch
auto_scale_lr = dict(enable=False, base_batch_size=16)
