# Table IV "w/o Radar+Image Init" (= Table VI "Uniform initialization"): the full model
# with uniform BEV queries only (same total count, num_queries); the proposal head and its
# 2D auxiliary loss stay.
# The same model as the Table VI row; only the printed row's name differs.
_base_ = ['./srcf-uav-tiny-init-uniform_r50_4f_320x832_36e_uav.py']

_table_row = dict(method='SRCF-UAV-tiny w/o Radar+Image Init (T.IV)',
                  modality='Img+Rad', backbone='R-50')
val_evaluator = dict(table_row=_table_row)
test_evaluator = dict(table_row=_table_row)
