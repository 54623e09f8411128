# SRCF-UAV-tiny (paper V-C, Tables I / IV / VI): ResNet-50, 320x832, 4 frames, L = 5,
# K = 32, alpha = beta = 0.5; AdamW 36 epochs, total batch 16 = 2 GPUs x 8.
_base_ = [
    '../_base_/models/srcf_uav_r50.py',
    '../_base_/datasets/uav_radar_camera.py',
    '../_base_/schedules/adamw_cosine_36e.py',
    '../_base_/default_runtime.py',
]

# ImageNet weights cannot be downloaded here: by default the backbone starts random and
# trains from scratch (the base model's scratch_backbone: no frozen stem, BatchNorm
# trained); `--cfg-options model.backbone_checkpoint=/path/r50.pth` (a local mmdet /
# torchvision ResNet-50 checkpoint) loads it and keeps the paper's frozen stem and
# frozen BatchNorm statistics. The paper's backbone lr x 0.1 stays in either case.
model = dict(data_preprocessor={{_base_.img_data_preprocessor}})

train_dataloader = dict(batch_size=8)     # x 2 GPUs = 16

_table_row = dict(method='SRCF-UAV-tiny', modality='Img+Rad', backbone='R-50')
val_evaluator = dict(table_row=_table_row)
test_evaluator = dict(table_row=_table_row)
