"""colorproc: colour models, luminance equalisation and image input/output.

Conversions take arrays with channels last and keep float32 and float64; see :func:`convert` for the
spaces. RGB means gamma-encoded sRGB unless a name says ``linear``.
"""

from .jit import ensure_cache as _ensure_cache

_ensure_cache()  # before any kernel is defined: numba must have a folder to cache them in

from .cie import (  # noqa: E402
    D65_WHITE,
    LINEAR_RGB_FROM_XYZ,
    XYZ_FROM_LINEAR_RGB,
    lab_to_rgb,
    lab_to_xyz,
    linear_rgb_to_xyz,
    rgb_to_lab,
    rgb_to_xyz,
    xyy_to_xyz,
    xyz_to_lab,
    xyz_to_linear_rgb,
    xyz_to_rgb,
    xyz_to_xyy,
)
from .difference import SCIELABBands, delta_e_2000, samples_per_degree, scielab
from .convert import CHANNELS, SPACES, conversion_path, convert
from .exposure import EQUALIZE_SPACES, EqualizeReport, Equalization, equalize, equalize_channel
from .errors import ColorprocError, ImageFileError, ImageTypeError, ImageValueError, IntegerScaleWarning
from .io import (
    ALPHA_POLICIES,
    DEFAULT_MAX_PIXELS,
    DEMOSAIC_METHODS,
    RAW_EXTENSIONS,
    WRITE_FORMATS,
    ClippingWarning,
    ImageData,
    RawMosaic,
    detect_format,
    read_image,
    read_raw_mosaic,
    write_image,
)
from .models import (
    RGB_FROM_YIQ,
    YIQ_FROM_RGB,
    HSIUndefined,
    InkLimitReport,
    cmy_to_rgb,
    cmyk_to_rgb,
    hsi_to_rgb,
    rgb_to_cmy,
    rgb_to_cmyk,
    rgb_to_hsi,
    rgb_to_yiq,
    yiq_to_rgb,
)
from .transfer import linear_to_srgb, srgb_to_linear

__version__ = "0.1.0"

__all__ = [
    "delta_e_2000",
    "scielab",
    "SCIELABBands",
    "samples_per_degree",
    "ALPHA_POLICIES",
    "DEFAULT_MAX_PIXELS",
    "DEMOSAIC_METHODS",
    "RAW_EXTENSIONS",
    "WRITE_FORMATS",
    "detect_format",
    "CHANNELS",
    "D65_WHITE",
    "LINEAR_RGB_FROM_XYZ",
    "RGB_FROM_YIQ",
    "SPACES",
    "XYZ_FROM_LINEAR_RGB",
    "YIQ_FROM_RGB",
    "EQUALIZE_SPACES",
    "ClippingWarning",
    "IntegerScaleWarning",
    "ColorprocError",
    "EqualizeReport",
    "Equalization",
    "HSIUndefined",
    "ImageData",
    "ImageFileError",
    "ImageTypeError",
    "ImageValueError",
    "InkLimitReport",
    "RawMosaic",
    "cmy_to_rgb",
    "cmyk_to_rgb",
    "conversion_path",
    "convert",
    "equalize",
    "equalize_channel",
    "hsi_to_rgb",
    "lab_to_rgb",
    "lab_to_xyz",
    "linear_rgb_to_xyz",
    "linear_to_srgb",
    "read_image",
    "read_raw_mosaic",
    "rgb_to_cmy",
    "rgb_to_cmyk",
    "rgb_to_hsi",
    "rgb_to_lab",
    "rgb_to_xyz",
    "rgb_to_yiq",
    "srgb_to_linear",
    "write_image",
    "xyy_to_xyz",
    "xyz_to_lab",
    "xyz_to_linear_rgb",
    "xyz_to_rgb",
    "xyz_to_xyy",
    "yiq_to_rgb",
]
