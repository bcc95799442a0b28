# Statistics of the fountain_sim simulation, published on /fountain/stats a few times a second.

# stamp: simulation time of the state these numbers describe; frame_id: the node's fixed frame.
std_msgs/Header header

# Index of the last completed step (0 before the first step).
uint64 step
# Time step of the last step [s].
float64 dt
# Wall-clock time the last step took [s].
float64 step_wall_time

# Fluid particles alive now.
uint32 particles_alive
# Particles emitted since the last reset, new and recycled ones together.
uint64 particles_emitted
# Of those, how many re-used a recycled (expired) particle.
uint64 particles_recycled
# Size of the particle pool (the most that can be alive at once).
uint32 particles_capacity

# Density error (compression) over the alive fluid particles: mean and max of max(rho/rho0 - 1, 0) [-].
float64 density_error_mean
float64 density_error_max
# Kinetic energy of the fluid [J] and the largest particle speed [m/s].
float64 kinetic_energy
float64 max_speed

# Simulated seconds per wall second achieved over the last publishing period [-].
float64 real_time_factor

# Pressure solver in use (e.g. "wcsph", "dfsph") and its iterations in the last step (1 for WCSPH).
string solver
uint32 solver_iterations
# Names of the effects the scene declared, in the order the step applies them.
string[] effects

# Steps rolled back and retried with a smaller time step since the last reset.
uint32 rollbacks
# True while the engine's step guard holds the simulation because it could not make a step pass its
# checks even at smaller steps; paused_reason then says when and why (empty otherwise). The last good
# state stays published; ~/reset or ~/load_scene goes on. (Pausing through ~/pause does not set these.)
bool guard_paused
string paused_reason
# Times the last-resort domain clamp had to move a particle since the last reset (0 in a healthy run).
uint64 clamp_count

# Per-stage wall time of the last step: stage_names[i] took stage_times[i] seconds.
string[] stage_names
float64[] stage_times
