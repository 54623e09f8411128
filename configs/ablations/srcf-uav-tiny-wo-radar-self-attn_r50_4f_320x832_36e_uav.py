# Table IV "w/o radar self-attention": the fusion attends to the encoder's radar features.
_base_ = ['../srcf_uav/srcf-uav-tiny_r50_4f_320x832_36e_uav.py']

model = dict(pts_bbox_head=dict(decoder=dict(layer_cfg=dict(radar_attn=None))))

_table_row = dict(method='SRCF-UAV-tiny w/o radar self-attention (T.IV)',
                  modality='Img+Rad', backbone='R-50')
val_evaluator = dict(table_row=_table_row)
test_evaluator = dict(table_row=_table_row)
