# CenterFusion-small image + radar baseline at SRCF-UAV-small's size: ResNet-101 + FPN,
# 640x1664, 36 epochs; otherwise centerfusion-tiny_* (one frame, a CenterNet head on the
# stride-4 FPN level 0, the radar points' frustum association, secondary heads).
_base_ = ['./centerfusion-tiny_r50_1f_320x832_36e_uav.py']

model = dict(img_backbone=dict(depth=101))

# SRCF-UAV-small's backbone and input: ResNet-101 (local ImageNet weights:
# --cfg-options model.backbone_checkpoint=/path/r101.pth), 640x1664 (the source width
# fitted to 1664 px, 640 rows cropped); the tiny baseline's pipelines with these aug steps
img_size = (640, 1664)
img_aug_train = dict(_base_.img_aug_train, final_size=img_size)
img_aug_test = dict(_base_.img_aug_test, final_size=img_size)
train_pipeline = [img_aug_train if t['type'] == img_aug_train['type'] else t
                  for t in _base_.train_pipeline]
test_pipeline = [img_aug_test if t['type'] == img_aug_test['type'] else t
                 for t in _base_.test_pipeline]
train_dataloader = dict(dataset=dict(pipeline=train_pipeline))
val_dataloader = dict(dataset=dict(pipeline=test_pipeline))
test_dataloader = dict(dataset=dict(pipeline=test_pipeline))

_table_row = dict(method='CenterFusion-small', modality='Img+Rad', backbone='R-101')
val_evaluator = dict(table_row=_table_row)
test_evaluator = dict(table_row=_table_row)
