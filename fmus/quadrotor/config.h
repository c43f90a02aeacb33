/* Quadrotor plant: identifier, token, value references and the model's data.
 *
 * Frames: inertial ENU (z up), body FLU (thrust along body +z); quaternion scalar-first,
 * body-to-inertial. See readme.md for the equations.
 */
#ifndef QUADROTOR_CONFIG_H
#define QUADROTOR_CONFIG_H

#define MODEL_IDENTIFIER Quadrotor
#define MODEL_IDENTIFIER_STRING "Quadrotor"
#define INSTANTIATION_TOKEN "{8c5e0f2a-4b1d-4e7a-9a36-2f0c7d1b5e93}"

/* Largest number of uniform RK4 sub-steps of h_max in one communication step (the lag
 * transient adds at most 160 more): bounds the work of one DoStep to well under a second
 * (about 0.3 s on a 2020s x86_64 core). */
#define MAX_SUBSTEPS_PER_STEP 1000000L

/* Value references, shared by FMI2.xml and FMI3.xml (0 is FMI 3's independent time). */
typedef enum {
    vr_time = 0,

    /* inputs */
    vr_thrust_cmd = 1,
    vr_torque_cmd_x = 2,
    vr_torque_cmd_y = 3,
    vr_torque_cmd_z = 4,
    vr_a_ext_x = 5,
    vr_a_ext_y = 6,
    vr_a_ext_z = 7,

    /* parameters */
    vr_mass = 10,
    vr_Jxx = 11,
    vr_Jyy = 12,
    vr_Jzz = 13,
    vr_g = 14,
    vr_drag_lin = 15,
    vr_drag_quad = 16,
    vr_tau_act = 17,
    vr_thrust_min = 18,
    vr_thrust_max = 19,
    vr_torque_max = 20,
    vr_h_max = 21,
    vr_x0 = 22, /* x0 .. wz0 are consecutive, in state order */
    vr_y0 = 23,
    vr_z0 = 24,
    vr_vx0 = 25,
    vr_vy0 = 26,
    vr_vz0 = 27,
    vr_qw0 = 28,
    vr_qx0 = 29,
    vr_qy0 = 30,
    vr_qz0 = 31,
    vr_wx0 = 32,
    vr_wy0 = 33,
    vr_wz0 = 34,
    vr_thrust0 = 35,

    /* outputs */
    vr_x = 40,
    vr_y = 41,
    vr_z = 42,
    vr_vx = 43,
    vr_vy = 44,
    vr_vz = 45,
    vr_qw = 46,
    vr_qx = 47,
    vr_qy = 48,
    vr_qz = 49,
    vr_roll = 50,
    vr_pitch = 51,
    vr_yaw = 52,
    vr_wx = 53,
    vr_wy = 54,
    vr_wz = 55,
    vr_thrust = 56,
    vr_torque_x = 57,
    vr_torque_y = 58,
    vr_torque_z = 59
} ValueReference;

/* Indices of the continuous state vector. */
enum {
    S_X, S_Y, S_Z,      /* position, inertial [m] */
    S_VX, S_VY, S_VZ,   /* velocity, inertial [m/s] */
    S_QW, S_QX, S_QY, S_QZ, /* attitude quaternion, body to inertial */
    S_WX, S_WY, S_WZ,   /* body rates [rad/s] */
    S_T,                /* applied collective thrust [N] */
    S_TX, S_TY, S_TZ,   /* applied body torques [N.m] */
    N_STATES
};

/* Indices of the input vector, in value-reference order. */
enum { U_THRUST, U_TX, U_TY, U_TZ, U_AX, U_AY, U_AZ, N_INPUTS };

typedef struct {
    double mass;       /* [kg] */
    double Jxx, Jyy, Jzz; /* principal inertia [kg.m2] */
    double g;          /* gravity [m/s2] */
    double drag_lin;   /* c1 [N.s/m] */
    double drag_quad;  /* c2 [N.s2/m2] */
    double tau_act;    /* actuator time constant [s], 0 = no lag */
    double thrust_min, thrust_max; /* [N] */
    double torque_max; /* [N.m], symmetric limit on each axis */
    double h_max;      /* largest internal RK4 step [s] */
    double start[N_STATES]; /* initial state; the initial torques are 0 */
} Parameters;

typedef struct {
    Parameters p;
    double u[N_INPUTS]; /* inputs, in value-reference order */
    double s[N_STATES]; /* state at the current communication point */
} ModelData;

#endif /* QUADROTOR_CONFIG_H */
