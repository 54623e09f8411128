"""Image + BEV drawing of srcf-uav samples (registered in mmdet3d's VISUALIZERS)."""
from .uav_visualizer import (UAVLocalVisualizer, build_uav_visualizer, draw_boxes_on_image,
                             draw_uav_sample, stack_panels, write_png)

__all__ = ['UAVLocalVisualizer', 'draw_uav_sample', 'draw_boxes_on_image', 'stack_panels',
           'write_png', 'build_uav_visualizer']
