# Table VI "Distance-Velocity-Aware Fusion": the full SRCF-UAV-tiny (K = 32,
# alpha = beta = 0.5). Listed for the table.
_base_ = ['../srcf_uav/srcf-uav-tiny_r50_4f_320x832_36e_uav.py']

_table_row = dict(method='SRCF-UAV-tiny Distance-Velocity-Aware Fusion (T.VI)',
                  modality='Img+Rad', backbone='R-50')
val_evaluator = dict(table_row=_table_row)
test_evaluator = dict(table_row=_table_row)
