"""The halftone area: error diffusion and ordered dithering beside Pillow, on a real photograph.

Input: scikit-image's ``camera`` (512 x 512, 8-bit grey) upscaled bicubically to the run's size
(2048 x 2048 with ``--size 2048``; 4096 x 4096 in a full run; 512 x 512 quick). Every contestant
halftones the same pixels to one bit; the reference peer is Pillow's ``Image.convert("1")``
(Floyd-Steinberg, integer error, raster order); ImageMagick's command line (Floyd-Steinberg and
Bayer 8x8, when it is installed) is the second peer. Quality is the HVS-filtered PSNR of the halftone against
the continuous-tone original (Gaussian eye model, sigma 1.5 px, 16 px border dropped;
:func:`halftone.metrics.hvs_psnr`), higher is better; the row's accuracy also carries the low-pass SSIM.

The fixed error-diffusion kernels run on numba's threads from a megapixel on (a wavefront of 4-row
bands, the same bits as one thread: :mod:`halftone._wavefront`); the "one thread" row shows Floyd-
Steinberg without it. The variable-coefficient methods (serpentine) prepare rows on a second
thread ahead of the diffusing one. Our contestants get the input as float32 in [0, 1] (what
:func:`colorproc.read_image` returns for an 8-bit file; the conversion is not timed) and, for
Floyd-Steinberg and Ostromoukhov, also as the uint8 array itself (read as it is, output float64).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .harness import Case, Config, Contestant, Reference

TITLE = "halftoning: error diffusion and ordered dither against Pillow on scikit-image's camera"


def _camera(config: Config) -> np.ndarray:
    import cv2
    import skimage.data

    h, w = config.size
    img = skimage.data.camera()
    if (h, w) != img.shape:
        img = cv2.resize(img, (w, h), interpolation=cv2.INTER_CUBIC)
    return np.ascontiguousarray(img)


def _quality_metric():
    from halftone.metrics import hvs_psnr, lowpass_ssim

    def metric(got: np.ndarray, ref: np.ndarray) -> dict:
        got = np.asarray(got, dtype=np.float64)
        if got.shape != ref.shape:
            return {"max_abs_error": None, "problem": f"shape {got.shape}, reference {ref.shape}"}
        levels = np.unique(got)
        return {
            "score": float(hvs_psnr(got, ref)),
            "score_name": "HVS-PSNR dB",
            "lowpass_ssim": float(lowpass_ssim(got, ref)),
            "mean_tone_error_8bit": float(abs(got.mean() - ref.mean()) * 255),
            "levels_in_output": int(levels.size),
        }

    return metric


def _f32(u8: np.ndarray) -> tuple:
    return (u8.astype(np.float32) * np.float32(1.0 / 255.0),)


def _pil_image(u8: np.ndarray) -> tuple:
    from PIL import Image

    return (Image.fromarray(u8, mode="L"),)


def _pil_fs(im):
    return im.convert("1")  # Floyd-Steinberg by default


def _pil_to_array(im) -> np.ndarray:
    return np.asarray(im, dtype=np.float64)


def _imagemagick() -> tuple[str | None, str]:
    """The ImageMagick command (``magick``, or IM6's ``convert``) and its version, or (None, why)."""
    import shutil
    import subprocess

    for name in ("magick", "convert-im6.q16", "convert"):
        exe = shutil.which(name)
        if exe is None:
            continue
        try:
            out = subprocess.run([exe, "-version"], capture_output=True, text=True, timeout=20).stdout
        except (OSError, subprocess.SubprocessError):
            continue
        first = out.splitlines()[0] if out else ""
        if first.startswith("Version: ImageMagick"):
            return exe, first.split()[2]
    return None, "ImageMagick is not installed (Debian: apt-get install imagemagick)"


def _imagemagick_contestants() -> list[Contestant]:
    """ImageMagick through its command line: the PGM is written before the clock starts; the timed
    call includes the process start and the PGM/PBM decoding and encoding, which the threshold row
    measures alone (subtract it to compare the dithering itself)."""
    import subprocess
    import tempfile

    exe, version = _imagemagick()
    # -monochrome would requantise through its own colour reduction (15 dB here); remapping to the
    # black-and-white palette of pattern:gray50 is ImageMagick's plain two-level Floyd-Steinberg
    rows = [("ImageMagick -dither FloydSteinberg -remap", ["-dither", "FloydSteinberg", "-remap", "pattern:gray50"],
             "Floyd-Steinberg to black and white"),
            ("ImageMagick -ordered-dither o8x8", ["-ordered-dither", "o8x8"], "Bayer 8x8"),
            ("ImageMagick -threshold 50% (start-up and I/O only)", ["-threshold", "50%"],
             "no dithering: the command's fixed cost")]
    if exe is None:
        return [Contestant(name, "ImageMagick", None, unavailable=version) for name, _, _ in rows]
    folder = Path(tempfile.mkdtemp(prefix="printkit-im-"))

    def prepare(u8):
        src = folder / "in.pgm"
        h, w = u8.shape
        src.write_bytes(b"P5 %d %d 255\n" % (w, h) + np.ascontiguousarray(u8).tobytes())
        return (src,)

    def run(args):
        def fn(src):
            dst = folder / "out.pbm"
            subprocess.run([exe, str(src), *args, "-depth", "1", f"pbm:{dst}"], check=True,
                           capture_output=True, timeout=600)
            return dst
        return fn

    def post(dst):
        from PIL import Image

        with Image.open(dst) as im:
            return np.asarray(im.convert("L"), dtype=np.float64) / 255.0

    return [Contestant(name, "ImageMagick", run(args), prepare=prepare, post=post, version=version,
                       note=f"{what}; command line: process start and PGM/PBM I/O included")
            for name, args, what in rows]


def case_halftone(config: Config) -> Case:
    import halftone

    def diffusion(method, **kw):
        return lambda img: halftone.error_diffusion(img, method, **kw)

    ours = []
    for name, fn, prep, note in [
        ("floyd-steinberg", diffusion("floyd-steinberg"), _f32, "float32 input"),
        ("floyd-steinberg (uint8 in)", diffusion("floyd-steinberg"), None, "the uint8 array as input"),
        ("floyd-steinberg one thread", diffusion("floyd-steinberg", threads=1), _f32,
         "threads=1: the calling thread alone (the rows above use numba's threads from 1 Mpx on)"),
        ("floyd-steinberg integer", diffusion("floyd-steinberg", integer=True), _f32,
         "Pillow's integer arithmetic: the same bits as Pillow"),
        ("floyd-steinberg serpentine", diffusion("floyd-steinberg", serpentine=True), _f32, ""),
        ("jarvis-judice-ninke", diffusion("jarvis-judice-ninke"), _f32, ""),
        ("stucki", diffusion("stucki"), _f32, ""),
        ("burkes", diffusion("burkes"), _f32, ""),
        ("sierra", diffusion("sierra"), _f32, ""),
        ("atkinson", diffusion("atkinson"), _f32, "diffuses 6/8 of the error"),
        ("ostromoukhov", diffusion("ostromoukhov"), _f32,
         "variable coefficients, serpentine; rows prepared on a second thread"),
        ("ostromoukhov one thread", diffusion("ostromoukhov", threads=1), _f32, "threads=1"),
        ("ostromoukhov (uint8 in)", diffusion("ostromoukhov"), None, "the uint8 array as input"),
        ("zhou-fang", diffusion("zhou-fang"), _f32, "variable coefficients + threshold modulation, seed 0"),
        ("random dither", lambda img: halftone.dither(img, "random"), _f32, "white-noise threshold, seed 0"),
        ("ordered o8x8", lambda img: halftone.ordered_dither(img, "o8x8"), _f32, "Bayer 8x8"),
        ("ordered clustered8", lambda img: halftone.ordered_dither(img, "clustered8"), _f32,
         "8x8 clustered dot"),
        ("ordered blue-noise 64", lambda img: halftone.dither(img, "blue-noise"), _f32,
         "void-and-cluster 64x64, seed 0"),
    ]:
        ours.append(Contestant(f"halftone {name}", "printkit", fn, prepare=prep, role="ours", note=note))
    # the floor for the memory-bound methods: "a numpy copy of the same array" (a new array,
    # its pages faulted in as our outputs' are; the copyto rows below write into an existing one)
    ours.append(Contestant("numpy copy of the float32 input (new array)", "numpy", lambda img: img.copy(), prepare=_f32,
                           role="floor", note="np.ndarray.copy: allocation and page faults included"))
    ours.append(Contestant("halftone direct binary search", "printkit",
                           lambda img: halftone.direct_binary_search(img), prepare=_f32, role="ours", slow=True,
                           note="DBS from Floyd-Steinberg, sigma 1.5, to a local minimum; the quality ceiling "
                                "(slow: timed on the crop)"))
    return Case(
        name="halftone camera",
        description="1-bit halftone of a grey photograph",
        make_input=lambda: _camera(config),
        reference=Reference(
            "the continuous-tone original (HVS-PSNR, sigma 1.5 px, 16 px border dropped)",
            lambda u8: u8.astype(np.float64) / 255.0,
            metric=_quality_metric(),
            units="dB",
        ),
        reference_peer="Pillow convert('1')",
        note="ratio to Pillow's Floyd-Steinberg; quality: HVS-PSNR in dB (higher is better).",
        contestants=ours
        + [
            Contestant("Pillow convert('1')", "Pillow", _pil_fs, prepare=_pil_image, post=_pil_to_array,
                       note="Floyd-Steinberg, integer error, raster order; PIL image made untimed"),
        ]
        + _imagemagick_contestants(),
    )


def build_cases(config: Config) -> list[Case]:
    return [case_halftone(config)]
