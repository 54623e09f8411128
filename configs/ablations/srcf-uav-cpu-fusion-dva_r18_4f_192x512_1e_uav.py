# Table VI "Distance-Velocity-Aware Fusion" at the CPU size: the full SRCF-UAV-cpu.
# Listed for the table.
_base_ = ['../srcf_uav/srcf-uav-cpu_r18_4f_192x512_1e_uav.py']

_table_row = dict(method='SRCF-UAV-cpu Distance-Velocity-Aware Fusion (T.VI)',
                  modality='Img+Rad', backbone='R-18')
val_evaluator = dict(table_row=_table_row)
test_evaluator = dict(table_row=_table_row)
