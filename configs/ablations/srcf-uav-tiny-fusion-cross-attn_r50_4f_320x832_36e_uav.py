# Table VI "Conventional cross attention": queries attend to all radar points of the
# sample (RadarCrossAttentionFusion) instead of the DVA fusion.
_base_ = ['../srcf_uav/srcf-uav-tiny_r50_4f_320x832_36e_uav.py']

model = dict(pts_bbox_head=dict(decoder=dict(layer_cfg=dict(
    fusion=dict(_delete_=True, type='RadarCrossAttentionFusion',
                embed_dims={{_base_.embed_dims}},
                num_heads=8, dropout=0.1, pc_range={{_base_.point_cloud_range}})))))

_table_row = dict(method='SRCF-UAV-tiny Conventional cross attention (T.VI)',
                  modality='Img+Rad', backbone='R-50')
val_evaluator = dict(table_row=_table_row)
test_evaluator = dict(table_row=_table_row)
