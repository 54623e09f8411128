# Table VI "RAR" at the CPU size: SpaRC-style range-adaptive radar aggregation instead of
# the DVA fusion (the same K nearest radar points as DVA).
_base_ = ['../srcf_uav/srcf-uav-cpu_r18_4f_192x512_1e_uav.py']

model = dict(pts_bbox_head=dict(decoder=dict(layer_cfg=dict(
    fusion=dict(_delete_=True, type='RARFusion', embed_dims={{_base_.embed_dims}},
                num_points={{_base_.num_radar_points_k}}, dropout=0.1)))))

_table_row = dict(method='SRCF-UAV-cpu RAR (T.VI)',
                  modality='Img+Rad', backbone='R-18')
val_evaluator = dict(table_row=_table_row)
test_evaluator = dict(table_row=_table_row)
