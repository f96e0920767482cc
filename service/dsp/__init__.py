"""Pure signal processing: arrays and parameters in, arrays or small frozen dataclasses out.

================= ==========================================================================
module            what it holds
================= ==========================================================================
``spectra``       amplitude spectra of Hann segments, line refinement between bins
``envelope``      the envelope of a band (band-pass + Hilbert in one FFT), at a reduced rate
``bispectrum``    MSB, MSB-SE and MSB coherence terms
``indicators``    MSB-SE of lines and bands, envelope line sums, time statistics
``segments``      the segment-length rule and the MSB-SE pairs left out
``velocity``      ISO 10816-3 velocity RMS from an acceleration spectrum
``bands``         the mean square of a window in a frequency band (the high band ``hf_energy``)
``trend``         monotonicity, trendability, prognosability
``kurtogram``     spectral kurtosis of bands and the fast kurtogram (Antoni 2007)
``whitening``     cepstral pre-whitening and the share of power in discrete lines
``faults``        the fault families of a bearing and the answer types of a diagnosis
``harmonic_sums`` squared-envelope spectra, their noise floor and a family's harmonic sum
``diagnosis``     the diagnosis of one window: bands, pre-whitening, scores and the decision
``evidence``      bounded evidence snapshots of one window for one bearing
================= ==========================================================================
"""
