"""halftone.press: the print job behind ``print-preview``, built on the screening algorithms of
:mod:`halftone`.

An image (or a rendered scene) is separated into C, M, Y, K through a printer model
(:mod:`~halftone.press.printer`, :mod:`~halftone.press.overlap`, :mod:`~halftone.press.separation`,
or an ICC profile: :mod:`~halftone.press.icc`), tone-linearised (:mod:`~halftone.press.tone`),
screened and simulated in bands (:mod:`~halftone.press.screening`), and written as plate files
(:mod:`~halftone.press.plates`) beside a preview and a report (:mod:`~halftone.press.pipeline`).
:mod:`~halftone.press.scene_input` renders scenes for it, :mod:`~halftone.press.batch` runs many
inputs, :mod:`~halftone.press.cli` is the ``print-preview`` command.

Nothing here is imported by :mod:`halftone` itself: ``import halftone`` stays the algorithms.
"""
