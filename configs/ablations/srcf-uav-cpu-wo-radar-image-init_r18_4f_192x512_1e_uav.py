# Table IV "w/o Radar+Image Init" at the CPU size (= Table VI "Uniform initialization"):
# the same model as that row; only the printed row's name differs.
_base_ = ['./srcf-uav-cpu-init-uniform_r18_4f_192x512_1e_uav.py']

_table_row = dict(method='SRCF-UAV-cpu w/o Radar+Image Init (T.IV)',
                  modality='Img+Rad', backbone='R-18')
val_evaluator = dict(table_row=_table_row)
test_evaluator = dict(table_row=_table_row)
