# Table VI "RAR": SpaRC-style range-adaptive radar aggregation instead of the DVA fusion.
_base_ = ['../srcf_uav/srcf-uav-tiny_r50_4f_320x832_36e_uav.py']

model = dict(pts_bbox_head=dict(decoder=dict(layer_cfg=dict(
    fusion=dict(_delete_=True, type='RARFusion', embed_dims={{_base_.embed_dims}},
                num_points={{_base_.num_radar_points_k}}, dropout=0.1)))))

_table_row = dict(method='SRCF-UAV-tiny RAR (T.VI)',
                  modality='Img+Rad', backbone='R-50')
val_evaluator = dict(table_row=_table_row)
test_evaluator = dict(table_row=_table_row)
