# Table IV "w/o Dist-Vel-Aware Fusion": no radar-camera fusion in the decoder (radar
# still initialises queries; the radar self-attention has no consumer without fusion).
_base_ = ['../srcf_uav/srcf-uav-tiny_r50_4f_320x832_36e_uav.py']

model = dict(pts_bbox_head=dict(decoder=dict(layer_cfg=dict(fusion=None))))

_table_row = dict(method='SRCF-UAV-tiny w/o Dist-Vel-Aware Fusion (T.IV)',
                  modality='Img+Rad', backbone='R-50')
val_evaluator = dict(table_row=_table_row)
test_evaluator = dict(table_row=_table_row)
