# Table VI "Radar+Image assisted initialization": the full SRCF-UAV-tiny (600 uniform +
# 100 radar + 10 proposals x 10 depths, proposals in 3D). Listed for the table.
_base_ = ['../srcf_uav/srcf-uav-tiny_r50_4f_320x832_36e_uav.py']

_table_row = dict(method='SRCF-UAV-tiny Radar+Image assisted initialization (T.VI)',
                  modality='Img+Rad', backbone='R-50')
val_evaluator = dict(table_row=_table_row)
test_evaluator = dict(table_row=_table_row)
