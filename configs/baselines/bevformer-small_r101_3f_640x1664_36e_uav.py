# BEVFormer-small image-only baseline (paper Table I): BEVFormer-tiny's modules at
# BEVFormer-small's sizes on the SRCF-UAV-small backbone and input (ResNet-101, 640x1664).
# As BEVFormer-small (fundamentalvision/BEVFormer projects/configs/bevformer/
# bevformer_small.py): C5 only through a 1-level FPN, 3 encoder layers, 6 decoder layers,
# 900 queries, a 150 x 150 BEV; its R101-DCN (caffe, DCNv2 in stages 3-4) is the plain
# R101 of SRCF-UAV-small here. BEV over our 72 x 36 m: 212 x 106 = 22472 queries at 0.34 m,
# BEVFormer-small's count (22500); z anchors, frames and losses as bevformer-tiny_*.
_base_ = ['./bevformer-tiny_r50_3f_320x832_36e_uav.py']

model = dict(img_backbone=dict(depth=101),
             pts_bbox_head=dict(encoder=dict(bev_h=106, bev_w=212)))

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

_table_row = dict(method='BEVFormer-small', modality='Img', backbone='R-101')
val_evaluator = dict(table_row=_table_row)
test_evaluator = dict(table_row=_table_row)
