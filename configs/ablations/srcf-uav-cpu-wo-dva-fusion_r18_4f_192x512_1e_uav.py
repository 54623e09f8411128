# Table IV "w/o Dist-Vel-Aware Fusion" at the CPU size: no radar-camera fusion in the
# decoder (radar still initialises queries; the radar self-attention has no consumer).
_base_ = ['../srcf_uav/srcf-uav-cpu_r18_4f_192x512_1e_uav.py']

model = dict(pts_bbox_head=dict(decoder=dict(layer_cfg=dict(fusion=None))))

_table_row = dict(method='SRCF-UAV-cpu w/o Dist-Vel-Aware Fusion (T.IV)',
                  modality='Img+Rad', backbone='R-18')
val_evaluator = dict(table_row=_table_row)
test_evaluator = dict(table_row=_table_row)
