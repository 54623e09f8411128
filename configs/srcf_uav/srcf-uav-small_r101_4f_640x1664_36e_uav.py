# SRCF-UAV-small (paper V-C, Table I): ResNet-101, 640x1664 input; otherwise the tiny
# model (4 frames, L = 5, K = 32, alpha = beta = 0.5), 36 epochs, total batch 16.
_base_ = ['./srcf-uav-tiny_r50_4f_320x832_36e_uav.py']

# ImageNet ResNet-101 weights: --cfg-options model.backbone_checkpoint=/path/r101.pth
model = dict(img_backbone=dict(depth=101))

# 640x1664: the source width (1920) fitted to 1664 px (-> 1664x936), 640 rows cropped.
img_size = (640, 1664)
img_aug_train = dict(_base_.img_aug_train, final_size=img_size)
img_aug_test = dict(_base_.img_aug_test, final_size=img_size)
# the base's pipelines with these aug steps (`_base_`: the parsed base config)
train_pipeline = [img_aug_train if t['type'] == img_aug_train['type'] else t
                  for t in _base_.train_pipeline]
test_pipeline = [img_aug_test if t['type'] == img_aug_test['type'] else t
                 for t in _base_.test_pipeline]
train_dataloader = dict(dataset=dict(pipeline=train_pipeline))
val_dataloader = dict(dataset=dict(pipeline=test_pipeline))
test_dataloader = dict(dataset=dict(pipeline=test_pipeline))
_table_row = dict(method='SRCF-UAV-small', modality='Img+Rad', backbone='R-101')
val_evaluator = dict(table_row=_table_row)
test_evaluator = dict(table_row=_table_row)
