# srcf-uav radar-camera dataset: 4 camera frames (key + 3 history) at 320x832 and the
# stacked radar sweeps (docs/data_format.md). Augmentation on images only (paper, IV-C).
custom_imports = dict(imports=['srcf_uav'],
                      allow_failed_imports=False)

dataset_type = 'UAVRadarCameraDataset'
data_root = 'data/uav/'
class_names = ['uav']
metainfo = dict(classes=class_names)
input_modality = dict(use_camera=True, use_radar=True, use_lidar=False)
data_prefix = dict(img='', radar='')
backend_args = None

num_frames = 4                # key + 3 history frames
img_size = (320, 832)         # (H, W) network input
radar_use_dim = 5             # x, y, z, rcs, v_r (6 adds the sweep time offset dt)

# Normalisation for the model's data_preprocessor: images are loaded BGR (cv2/mmcv),
# ImageNet statistics in RGB order (model configs: data_preprocessor=img_data_preprocessor).
img_data_preprocessor = dict(
    type='Det3DDataPreprocessor', mean=[123.675, 116.28, 103.53],
    std=[58.395, 57.12, 57.375], bgr_to_rgb=True, pad_size_divisor=32)

# Ratio 1 = the source width fitted to 832 px (1920x1080 -> 832x468), one scale for x and
# y; the crop then keeps 320 of the 468 rows. Training: ratio, crop position and flip drawn
# per sample (the same for all 4 frames); test: ratio 1, centred crop.
img_aug_train = dict(
    type='UAVImageAug3D', final_size=img_size, resize_ratio_range=(0.9, 1.2),
    keep_ratio=True, crop_x_range=(0.0, 1.0), crop_y_range=(0.0, 1.0), flip_prob=0.5,
    photometric=dict(prob=0.5, brightness_delta=32, contrast_range=(0.75, 1.25),
                     saturation_range=(0.75, 1.25), hue_delta=9),
    test_mode=False)
img_aug_test = dict(
    type='UAVImageAug3D', final_size=img_size, test_resize_ratio=1.0, keep_ratio=True,
    test_crop_x=0.5, test_crop_y=0.5, test_mode=True)

meta_keys = ('cam2img', 'ori_cam2img', 'lidar2cam', 'lidar2img', 'ori_lidar2img',
             'img_timestamp', 'timestamp', 'radar_origin', 'radar_fields', 'num_pts_feats',
             'scene', 'lighting', 'drone_model', 'camera_pitch_deg', 'token', 'sample_idx',
             'img_path', 'filename', 'img_shape', 'ori_shape', 'pad_shape', 'num_views',
             'num_frames', 'num_cams', 'img_aug_matrix', 'flip', 'scale_factor',
             'box_type_3d', 'box_mode_3d', 'ann_file')

# undistort='deferred': the loader keeps the distorted frames and UAVImageAug3D undistorts
# them in the same remap as its resize/crop/flip (one remap at 320x832 instead of one at
# 1920x1080 per frame: ~2x the samples/s of undistort=True, same geometry).
train_pipeline = [
    dict(type='LoadUAVMultiFrameImages', num_frames=num_frames, undistort='deferred',
         to_float32=False, color_type='color', pad_missing=None, backend_args=backend_args),
    dict(type='LoadUAVRadarPoints', use_dim=radar_use_dim, backend_args=backend_args),
    dict(type='LoadAnnotations3D', with_bbox_3d=True, with_label_3d=True, with_bbox=True,
         with_label=True, with_bbox_depth=True),
    img_aug_train,
    dict(type='Pack3DDetInputs',
         keys=['img', 'points', 'gt_bboxes_3d', 'gt_labels_3d', 'gt_bboxes',
               'gt_bboxes_labels', 'centers_2d', 'depths'],
         meta_keys=meta_keys),
]
test_pipeline = [
    dict(type='LoadUAVMultiFrameImages', num_frames=num_frames, undistort='deferred',
         to_float32=False, color_type='color', pad_missing=None, backend_args=backend_args),
    dict(type='LoadUAVRadarPoints', use_dim=radar_use_dim, backend_args=backend_args),
    img_aug_test,
    dict(type='Pack3DDetInputs', keys=['img', 'points'], meta_keys=meta_keys),
]

_dataset = dict(type=dataset_type, data_root=data_root, metainfo=metainfo,
                modality=input_modality, data_prefix=data_prefix, box_type_3d='LiDAR',
                backend_args=backend_args)
train_dataloader = dict(
    batch_size=8,             # paper: total 16 on 2 GPUs
    num_workers=4,
    persistent_workers=True,
    drop_last=False,
    sampler=dict(type='DefaultSampler', shuffle=True),
    dataset=dict(**_dataset, ann_file='uav_infos_train.pkl', pipeline=train_pipeline,
                 test_mode=False, filter_empty_gt=True))
val_dataloader = dict(
    batch_size=1,
    num_workers=2,
    persistent_workers=True,
    drop_last=False,
    sampler=dict(type='DefaultSampler', shuffle=False),
    dataset=dict(**_dataset, ann_file='uav_infos_val.pkl', pipeline=test_pipeline,
                 test_mode=True))
test_dataloader = dict(
    batch_size=1,
    num_workers=2,
    persistent_workers=True,
    drop_last=False,
    sampler=dict(type='DefaultSampler', shuffle=False),
    dataset=dict(**_dataset, ann_file='uav_infos_test.pkl', pipeline=test_pipeline,
                 test_mode=True))
# The paper's scores (nuScenes matching in BEV at 0.5/1/2/4 m, TP errors at 2 m, plus AHE)
# with Table V's breakdowns; the JSON lands beside the log (work_dir/<timestamp>/).
# dist_mode='3d' matches on the 3D centre distance instead (height counts in ATE too).
val_evaluator = dict(
    type='UAVMetric', dist_thresholds=(0.5, 1.0, 2.0, 4.0), tp_dist_threshold=2.0,
    min_recall=0.1, min_precision=0.1, dist_mode='bev', max_range=None, range_dims=3,
    max_boxes_per_sample=500, breakdown=('drone_model', 'lighting', 'scene', 'range'),
    range_bands=(0.0, 10.0, 20.0, 30.0, 40.0),
    # Table V's Daytime / Night rows (the simulator's dusk is counted as daytime)
    merged_breakdown=dict(day_night=dict(key='lighting', groups=dict(
        daytime=('sunny', 'cloudy', 'dusk'), night=('night',)))),
    table_row=dict(method='SRCF-UAV', modality='Img+Rad', backbone=''))
test_evaluator = val_evaluator

vis_backends = [dict(type='LocalVisBackend')]
visualizer = dict(type='UAVLocalVisualizer', vis_backends=vis_backends, name='visualizer',
                  bev_range=(-20.0, 0.0, 20.0, 40.0), bev_resolution=0.05, img_bgr=True)
