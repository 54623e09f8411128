# BEVFormer-small image-only baseline (paper Table I): BEVFormer-tiny's modules at
# BEVFormer-small's sizes on the SRCF-UAV-small backbone and input (ResNet-101, 640x1664).
# As BEVFormer-small (fundamentalvision/BEVFormer projects/configs/bevformer/
# bevformer_small.py): C5 only through a 1-level FPN, 3 encoder layers, 6 decoder layers,
# 900 queries, a 150 x 150 BEV; its R101-DCN (caffe, DCNv2 in stages 3-4) is the plain
# R101 of SRCF-UAV-small here. BEV over our 72 x 36 m: 212 x 106 = 22472 queries at 0.34 m,
# BEVFormer-small's count (22500); z anchors, frames and losses as bevformer-tiny_*.
_base_ = ['../srcf_uav/srcf-uav-small_r101_4f_640x1664_36e_uav.py']

embed_dims = 256
num_levels = 1
num_frames = 3
point_cloud_range = {{_base_.point_cloud_range}}

model = dict(
    radar_encoder=None,
    img_backbone=dict(out_indices=(3, )),
    img_neck=dict(in_channels=[2048], out_channels=embed_dims, num_outs=num_levels),
    pts_bbox_head=dict(
        type='BEVFormerHead',
        query_init=None,
        num_frames=num_frames,
        encoder=dict(
            type='BEVFormerEncoder', pc_range=point_cloud_range, bev_h=106, bev_w=212,
            embed_dims=embed_dims, num_layers=3, num_levels=num_levels, num_z_anchors=8,
            z_anchor_margin=0.5,
            layer_cfg=dict(num_heads=8, tsa_points=4, sca_points=16, num_bev_queue=2,
                           ffn_hidden=512, dropout=0.1, ffn_drop=0.1)),
        decoder=dict(
            _delete_=True, type='BEVFormerDecoder', num_query=900, num_layers=6,
            embed_dims=embed_dims, num_classes={{_base_.num_classes}}, num_heads=8,
            num_points=4, ffn_hidden=512, dropout=0.1, ffn_drop=0.1)))

# 3 frames (the dataset config loads 4): the loaders below, the rest as the base's
train_pipeline = [
    dict(type='LoadUAVMultiFrameImages', num_frames=num_frames, undistort='deferred',
         to_float32=False, color_type='color', pad_missing=None, backend_args=None),
    dict(type='LoadUAVRadarPoints', use_dim={{_base_.radar_use_dim}}, backend_args=None),
    dict(type='LoadAnnotations3D', with_bbox_3d=True, with_label_3d=True, with_bbox=True,
         with_label=True, with_bbox_depth=True),
    {{_base_.img_aug_train}},
    dict(type='Pack3DDetInputs',
         keys=['img', 'points', 'gt_bboxes_3d', 'gt_labels_3d', 'gt_bboxes',
               'gt_bboxes_labels', 'centers_2d', 'depths'],
         meta_keys={{_base_.meta_keys}}),
]
test_pipeline = [
    dict(type='LoadUAVMultiFrameImages', num_frames=num_frames, undistort='deferred',
         to_float32=False, color_type='color', pad_missing=None, backend_args=None),
    dict(type='LoadUAVRadarPoints', use_dim={{_base_.radar_use_dim}}, backend_args=None),
    {{_base_.img_aug_test}},
    dict(type='Pack3DDetInputs', keys=['img', 'points'], meta_keys={{_base_.meta_keys}}),
]
train_dataloader = dict(dataset=dict(pipeline=train_pipeline))
val_dataloader = dict(dataset=dict(pipeline=test_pipeline))
test_dataloader = dict(dataset=dict(pipeline=test_pipeline))

_table_row = dict(method='BEVFormer-small', modality='Img', backbone='R-101')
val_evaluator = dict(table_row=_table_row)
test_evaluator = dict(table_row=_table_row)
