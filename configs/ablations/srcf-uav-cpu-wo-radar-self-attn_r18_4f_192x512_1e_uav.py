# Table IV "w/o radar self-attention" at the CPU size: the fusion attends to the radar
# encoder's features directly.
_base_ = ['../srcf_uav/srcf-uav-cpu_r18_4f_192x512_1e_uav.py']

model = dict(pts_bbox_head=dict(decoder=dict(layer_cfg=dict(radar_attn=None))))

_table_row = dict(method='SRCF-UAV-cpu w/o radar self-attention (T.IV)',
                  modality='Img+Rad', backbone='R-18')
val_evaluator = dict(table_row=_table_row)
test_evaluator = dict(table_row=_table_row)
