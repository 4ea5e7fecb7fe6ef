/*
 * parameters.h - GENERATED from dsp_sim/controllers/wire_parameters.py by
 *   python -m dsp_sim.controllers.wire_parameters header > firmware/src/parameters.h
 * Do not edit: tests/test_parameters.py checks it against the table.
 * Protocol v2 parameter ids (PARAM_SET = 0x40 + id, PARAM_VALUE = 0x60 + id)
 * and wire types; units, ranges and defaults are in docs/protocol.md.
 */
#ifndef PMSM_PARAMETERS_H
#define PMSM_PARAMETERS_H

#define PFW_T_F64 0
#define PFW_T_U8 1
#define PFW_T_U16 2
#define PFW_T_U32 3
#define PFW_T_ENUM 4

#define PFW_PARAM_CONTROLLER 0  /* enum -: controller */
#define PFW_PARAM_N2 1  /* u16 -: n2 */
#define PFW_PARAM_LAMBDA_OMEGA 2  /* f64 -: lambda_omega */
#define PFW_PARAM_LAMBDA_I 3  /* f64 -: lambda_i */
#define PFW_PARAM_KP 4  /* f64 1/s: kp */
#define PFW_PARAM_K1 5  /* f64 -: k1 */
#define PFW_PARAM_K2 6  /* f64 -: k2 */
#define PFW_PARAM_M 7  /* f64 -: m */
#define PFW_PARAM_RS 8  /* f64 Ohm: model.rs_ohm */
#define PFW_PARAM_LS 9  /* f64 H: model.ls_h */
#define PFW_PARAM_PSI_M 10  /* f64 Wb: model.psi_m_wb */
#define PFW_PARAM_J 11  /* f64 kg m2: model.j_kgm2 */
#define PFW_PARAM_B 12  /* f64 N m s: model.b_nms */
#define PFW_PARAM_POLE_PAIRS 13  /* u8 -: model.pole_pairs */
#define PFW_PARAM_TS 14  /* f64 s: ts_s */
#define PFW_PARAM_SENSING 15  /* enum -: sensing */
#define PFW_PARAM_CPR 16  /* u32 -: encoder.counts_per_rev */
#define PFW_PARAM_ADC_BITS 17  /* u8 -: adc.bits */
#define PFW_PARAM_ADC_FS 18  /* f64 A: adc.full_scale_a */
#define PFW_PARAM_SPEED_ESTIMATOR 19  /* enum -: speed_estimator */
#define PFW_PARAM_SPEED_WINDOW 20  /* u8 -: speed_window */
#define PFW_PARAM_SPEED_TAU 21  /* f64 s: speed_tau_s */
#define PFW_PARAM_SPEED_BW 22  /* f64 rad/s: speed_bw_rad_s */
#define PFW_PARAM_OC_TRIP 23  /* f64 A: protect_overcurrent_a */
#define PFW_PARAM_STILL_CURRENT 24  /* f64 A: protect_no_motion_a */
#define PFW_PARAM_STILL_PERIODS 25  /* u16 -: protect_no_motion_periods */
#define PFW_PARAM_VDC_MIN 26  /* f64 V: protect_vdc_min_v */
#define PFW_PARAM_VDC_MAX 27  /* f64 V: protect_vdc_max_v */

#define PFW_N_PARAMS 28
#define PFW_PARAM_SET_BASE 0x40
#define PFW_PARAM_VALUE_BASE 0x60
#define PFW_MAX_PARAMS 32

/* wire type of each id, PFW_PARAM_TYPES[id] */
#define PFW_PARAM_TYPES { PFW_T_ENUM, PFW_T_U16, PFW_T_F64, PFW_T_F64, PFW_T_F64, PFW_T_F64, PFW_T_F64, PFW_T_F64, PFW_T_F64, PFW_T_F64, PFW_T_F64, PFW_T_F64, PFW_T_F64, PFW_T_U8, PFW_T_F64, PFW_T_ENUM, PFW_T_U32, PFW_T_U8, PFW_T_F64, PFW_T_ENUM, PFW_T_U8, PFW_T_F64, PFW_T_F64, PFW_T_F64, PFW_T_F64, PFW_T_U16, PFW_T_F64, PFW_T_F64 }

#endif /* PMSM_PARAMETERS_H */
