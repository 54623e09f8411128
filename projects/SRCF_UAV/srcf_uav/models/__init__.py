"""SRCF-UAV model modules; importing registers them with mmdet3d's registries
(``MODELS`` / ``TASK_UTILS``). One import per module of this package."""
from . import box_coding, ray_utils  # noqa: F401  (helpers, no registered classes)
from .adaptive_mixing import AdaptiveMixing
from .bevformer_decoder import BEVFormerDecoder
from .bevformer_encoder import BEVFormerEncoder, BEVFormerEncoderLayer
from .bevformer_head import BEVFormerHead
from .centerfusion_head import CenterFusionHead
from .dva_fusion import DVAFusion
from .frustum_association import FrustumRadarAssociation
from .heatmap_ray_refiner import HeatmapRayRefiner
from .hungarian_assigner import UAVHungarianAssigner3D
from .instance_level_fusion import InstanceLevelFusion
from .lss_view_transform import LSSViewTransform
from .nms_free_coder import NMSFreeBBoxCoder
from .polar_hungarian_assigner import PolarHungarianAssigner3D
from .polar_query_init import PolarQueryInit
from .proposal_head import UAVProposalHead
from .query_denoising import QueryDenoising
from .query_init import RadarImageQueryInit
from .racformer_decoder import RaCFormerDecoder, RaCFormerDecoderLayer
from .racformer_head import RaCFormerHead
from .radar_camera_gating import RadarCameraGating
from .radar_conv_gru import RadarConvGRU
from .radar_encoder import RadarFeatures, RadarMLPEncoder
from .radar_fusion_baselines import RadarCrossAttentionFusion, RARFusion
from .radar_guided_bev_attention import RadarGuidedBEVAttention
from .radar_objectness import RadarObjectness
from .radar_pillar_bev import RadarBEVFeatures, RadarPillarBEVEncoder
from .radar_points_encoder import RadarPointsEncoder
from .radar_self_attention import RadarSelfAttention
from .ray_sampling import RayBEVSampling, RaySpatialTemporalSampling
from .rcm_fusion_encoder import RCMFusionEncoder, RCMFusionEncoderLayer
from .rcm_fusion_head import RCMFusionHead
from .scale_adaptive_attention import ScaleAdaptiveSelfAttention
from .spatial_cross_attention import SpatialCrossAttention
from .spatial_temporal_sampling import SpatialTemporalSampling
from .srcf_uav import SRCFUAV
from .srcf_uav_decoder import SRCFUAVDecoder, SRCFUAVDecoderLayer
from .srcf_uav_head import SRCFUAVHead
from .temporal_self_attention import TemporalSelfAttention

__all__ = [
    'AdaptiveMixing', 'DVAFusion', 'UAVHungarianAssigner3D', 'NMSFreeBBoxCoder',
    'UAVProposalHead', 'QueryDenoising', 'RadarImageQueryInit', 'RadarFeatures', 'RadarMLPEncoder',
    'RadarCrossAttentionFusion', 'RARFusion', 'RadarSelfAttention',
    'ScaleAdaptiveSelfAttention', 'SpatialTemporalSampling', 'SRCFUAV', 'SRCFUAVDecoder',
    'SRCFUAVDecoderLayer', 'SRCFUAVHead', 'box_coding', 'ray_utils', 'CenterFusionHead',
    'FrustumRadarAssociation', 'RadarPointsEncoder',
    'PolarHungarianAssigner3D', 'PolarQueryInit', 'RaCFormerDecoder', 'RaCFormerDecoderLayer',
    'RaCFormerHead', 'RadarBEVFeatures', 'RadarPillarBEVEncoder', 'RayBEVSampling',
    'RaySpatialTemporalSampling', 'LSSViewTransform', 'RadarConvGRU',
    'BEVFormerDecoder', 'BEVFormerEncoder', 'BEVFormerEncoderLayer', 'BEVFormerHead',
    'SpatialCrossAttention', 'TemporalSelfAttention',
    'InstanceLevelFusion', 'RadarCameraGating', 'RadarGuidedBEVAttention',
    'RCMFusionEncoder', 'RCMFusionEncoderLayer', 'RCMFusionHead', 'RadarObjectness',
    'HeatmapRayRefiner',
]
