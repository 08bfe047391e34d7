# Payload Monte Carlo on panda_line: the tool carries a payload the scaler's
# model does not know (0.1 to 3 kg, the Panda's rated payload, its centre of
# mass up to 8 cm off the flange), the links are heavier or lighter than
# modelled (5 % standard deviation), and the sensors' noise has a new seed
# each run. Each draw runs twice: without and with the model-error margins
# (filter.margin: 30 % of the torque, 4 % of the velocity limits kept free).
#   trajscale sweep panda_payload --out panda_payload.parquet
name: panda_payload
description: Panda line, unknown payload and mass error, with and without margins.

base: panda_line                # configs/panda_line.yaml (2 s simulated)
noise: true                     # its measurement noise, the seed drawn below

grid:
  filter.margin:
    - {}                        # none: the plain loop
    - {torque: 0.3, velocity: 0.04}

random:
  count: 100
  seed: 2024
  values:
    simulation.plant.payload.mass: {uniform: [0.1, 3.0]}          # [kg]
    simulation.plant.payload.com: {uniform: [0.0, 0.08], size: 3} # [m], tool frame
    simulation.plant.mass_scale: {normal: [1.0, 0.05], within: [0.85, 1.15]}
    simulation.noise.seed: {integers: [0, 999999]}

pass:
  e_max: 0.05                   # [rad], besides the limits and the arrival
