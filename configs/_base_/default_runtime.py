# mmdet3d-style runtime: hooks, a checkpoint every epoch, logging, environment.
default_scope = 'mmdet3d'

default_hooks = dict(
    timer=dict(type='IterTimerHook'),
    logger=dict(type='LoggerHook', interval=50),
    param_scheduler=dict(type='ParamSchedulerHook'),
    checkpoint=dict(type='CheckpointHook', interval=1, max_keep_ckpts=3),
    sampler_seed=dict(type='DistSamplerSeedHook'),
    visualization=dict(type='Det3DVisualizationHook'))

env_cfg = dict(
    cudnn_benchmark=False,
    mp_cfg=dict(mp_start_method='fork', opencv_num_threads=0),
    dist_cfg=dict(backend='nccl'))

# With --launcher pytorch: DDP that also wraps a CPU module (srcf_uav/engine), and unused
# parameters allowed (skipped proposal loss, empty radar, the w/o-fusion ablation).
model_wrapper_cfg = dict(type='mmdet3d.UAVDistributedDataParallel',   # scoped: the runner looks
                         find_unused_parameters=True)      # it up in mmengine's root

# A runner whose checkpoint errors name the file; one seed for every run (mmengine draws a
# new one per run otherwise: two trainings of one command differed, 3.35 vs 3.92 % mAP).
runner_type = 'mmdet3d.UAVRunner'
randomness = dict(seed=0)

log_processor = dict(type='LogProcessor', window_size=50, by_epoch=True)
log_level = 'INFO'

# Visualisation: the dataset config (_base_/datasets/uav_radar_camera.py) defines
#   vis_backends = [dict(type='LocalVisBackend')]
#   visualizer = dict(type='UAVLocalVisualizer', vis_backends=vis_backends, ...)
# and mmengine refuses a key defined in two _base_ files, so they are not repeated here.

load_from = None
resume = False
