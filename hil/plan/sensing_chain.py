"""The sensing chain of a run as explicit settings (issue 16): what lies between the motor
and the controller's ω and i_dq.

Plant-side settings (this table) change the emulated sensors and drive; the controller
decodes with the same encoder and ADC settings (``run_plan.build_configs`` hands the
plant's to it). The controller's own part of the chain — its speed estimator — is a
controller setting (``ControllerParams.speed_estimator``, ``speed_window``,
``speed_tau_s``, ``speed_bw_rad_s``), carried over the wire as protocol v2 parameters.

An experiment fixes its chain in ``Experiment.chain`` and a sweep point may change it in
``SweepPoint.chain``: ``(("vdc_v", 800.0), ("encoder_bits", 17))``. docs/experiments.md,
"Sensing chain", lists the names.
"""

from __future__ import annotations

from dataclasses import replace

from plant_rt.errors import ConfigError
from plant_rt.params import EncoderParams, PlantConfig

#: name → (what it sets, meaning); every entry is a PlantConfig field or a way to write one
CHAIN_SETTINGS = {
    "vdc_v": ("inverter.vdc_v", "DC-bus voltage, V (SENSOR_CUR carries it to the DUT)"),
    "counts_per_rev": ("encoder.counts_per_rev", "encoder counts per mechanical revolution"),
    "encoder_lines": ("encoder.counts_per_rev", "incremental encoder: lines × 4 counts/rev"),
    "encoder_bits": ("encoder.counts_per_rev", "absolute encoder: 2^bits counts/rev"),
    "adc_bits": ("adc.bits", "phase-current ADC bits"),
    "adc_full_scale_a": ("adc.full_scale_a", "phase-current ADC range ±, A"),
    "adc_noise_std_a": ("adc.noise_std_a", "Gaussian noise added before coding, A (seeded)"),
    "adc_offset_a": ("adc.offset_a", "offset added before coding, A"),
    "sample_delay_periods": ("timing.sample_delay_periods",
                             "the sample of period k was taken at period k − d"),
    "compute_delay_periods": ("timing.compute_delay_periods",
                              "the state computed in period k applies from k + d"),
    "seed": ("seed", "seed of the ADC noise"),
}


def apply_chain(plant: PlantConfig, chain) -> PlantConfig:
    """``plant`` with the chain settings (a dict or (name, value) pairs) applied in order."""
    for name, value in (chain.items() if isinstance(chain, dict) else chain):
        if name not in CHAIN_SETTINGS:
            raise ConfigError(f"unknown sensing-chain setting {name!r}: allowed are "
                              f"{', '.join(CHAIN_SETTINGS)}")
        if name == "encoder_lines":
            plant = replace(plant, encoder=EncoderParams.incremental(value))
            continue
        if name == "encoder_bits":
            plant = replace(plant, encoder=EncoderParams.absolute(value))
            continue
        target = CHAIN_SETTINGS[name][0]
        if "." in target:
            group, field = target.split(".")
            plant = replace(plant, **{group: replace(getattr(plant, group), **{field: value})})
        else:
            plant = replace(plant, **{target: value})
    return plant


def describe_chain(plant: PlantConfig, control) -> str:
    """The chain of a run in one line, as reports and tests state it."""
    if control.sensing == "ideal":
        return "ideal: the plant's own state, no sensors, no delays"
    est = control.speed_estimator
    est_text = {"difference": "count difference over one period",
                "window": f"count difference over {control.speed_window} periods",
                "lowpass": f"one-period difference, low-pass τ = {control.speed_tau_s * 1e3:g} ms",
                "observer": f"tracking observer, poles at exp(−{control.speed_bw_rad_s:g}·Ts)",
                }[est]
    a, t = plant.adc, plant.timing
    noise = f", noise {a.noise_std_a:g} A" if a.noise_std_a else ""
    return (f"encoder {plant.encoder.describe()}, speed: {est_text}, {a.bits}-bit ADC "
            f"±{a.full_scale_a:g} A{noise}, bus {plant.inverter.vdc_v:g} V, delays "
            f"sample {t.sample_delay_periods} / compute {t.compute_delay_periods} periods")
