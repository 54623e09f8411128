# RCM-Fusion-small image + radar baseline (paper Table I): rcm-fusion-tiny_*'s modules on
# the bevformer-small_* BEV (212 x 106 at 0.34 m, BEVFormer-small's cell count; RCM r101:
# 200 x 200), decoder (6 layers, 900 queries), backbone and input (ResNet-101, 640x1664),
# here through RCM's 4-level FPN (C2..C5, 256 ch). Radar pillars of one BEV cell (0.34 m:
# no resize), PFN 32, dense 3x3 convs 64-128-256 (RCM: spconv). Refinement, gating,
# one frame, losses as rcm-fusion-tiny_*.
_base_ = ['./rcm-fusion-tiny_r50_1f_320x832_36e_uav.py']

bev_h, bev_w = 106, 212
point_cloud_range = _base_.point_cloud_range
# one BEV cell of the 72 x 36 m range
pillar_size = ((point_cloud_range[3] - point_cloud_range[0]) / bev_w,
               (point_cloud_range[4] - point_cloud_range[1]) / bev_h)
model = dict(img_backbone=dict(depth=101),
             radar_encoder=dict(pillar_size=pillar_size),
             pts_bbox_head=dict(encoder=dict(bev_h=bev_h, bev_w=bev_w)))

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

_table_row = dict(method='RCM-Fusion-small', modality='Img+Rad', backbone='R-101')
val_evaluator = dict(table_row=_table_row)
test_evaluator = dict(table_row=_table_row)
