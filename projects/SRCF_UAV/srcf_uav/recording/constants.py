"""Constants of the raw recording layout (the data contract between recorders, the
simulator, the converters and the plugin)."""
FORMAT_VERSION = 1
RADAR_FIELDS = ('x', 'y', 'z', 'v_r', 'snr', 'noise')
RADAR_DIM = len(RADAR_FIELDS)
SCENES = ('playground', 'rooftop')
LIGHTINGS = ('sunny', 'cloudy', 'dusk', 'night')
DISTORTION_MODELS = {'rational_polynomial': 8, 'plumb_bob': 5, 'none': 0}
