# SRCF-UAV-small (paper V-C, Table I): ResNet-101, 640x1664 input; otherwise the tiny
# model (4 frames, L = 5, K = 32, alpha = beta = 0.5), 36 epochs, total batch 16.
_base_ = ['./srcf-uav-tiny_r50_4f_320x832_36e_uav.py']

# ImageNet ResNet-101 weights: --cfg-options model.backbone_checkpoint=/path/r101.pth
model = dict(img_backbone=dict(depth=101))

# 640x1664: the source width (1920) fitted to 1664 px (-> 1664x936), 640 rows cropped.
img_size = (640, 1664)
img_aug_train = dict(
    type='UAVImageAug3D', final_size=img_size, resize_ratio_range=(0.9, 1.2),
    keep_ratio=True, crop_x_range=(0.0, 1.0), crop_y_range=(0.0, 1.0), flip_prob=0.5,
    photometric=dict(prob=0.5, brightness_delta=32, contrast_range=(0.75, 1.25),
                     saturation_range=(0.75, 1.25), hue_delta=9),
    test_mode=False)
img_aug_test = dict(
    type='UAVImageAug3D', final_size=img_size, test_resize_ratio=1.0, keep_ratio=True,
    test_crop_x=0.5, test_crop_y=0.5, test_mode=True)
train_pipeline = [
    dict(type='LoadUAVMultiFrameImages', num_frames={{_base_.num_frames}},
         undistort='deferred', to_float32=False, color_type='color', pad_missing=None,
         backend_args=None),
    dict(type='LoadUAVRadarPoints', use_dim={{_base_.radar_use_dim}}, backend_args=None),
    dict(type='LoadAnnotations3D', with_bbox_3d=True, with_label_3d=True, with_bbox=True,
         with_label=True, with_bbox_depth=True),
    img_aug_train,
    dict(type='Pack3DDetInputs',
         keys=['img', 'points', 'gt_bboxes_3d', 'gt_labels_3d', 'gt_bboxes',
               'gt_bboxes_labels', 'centers_2d', 'depths'],
         meta_keys={{_base_.meta_keys}}),
]
test_pipeline = [
    dict(type='LoadUAVMultiFrameImages', num_frames={{_base_.num_frames}},
         undistort='deferred', to_float32=False, color_type='color', pad_missing=None,
         backend_args=None),
    dict(type='LoadUAVRadarPoints', use_dim={{_base_.radar_use_dim}}, backend_args=None),
    img_aug_test,
    dict(type='Pack3DDetInputs', keys=['img', 'points'], meta_keys={{_base_.meta_keys}}),
]
train_dataloader = dict(dataset=dict(pipeline=train_pipeline))
val_dataloader = dict(dataset=dict(pipeline=test_pipeline))
test_dataloader = dict(dataset=dict(pipeline=test_pipeline))
_table_row = dict(method='SRCF-UAV-small', modality='Img+Rad', backbone='R-101')
val_evaluator = dict(table_row=_table_row)
test_evaluator = dict(table_row=_table_row)
