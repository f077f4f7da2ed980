# @package _global_
# Spot the Difference on somgen's MP3D episodes (habitat-lab; needs `import somgen.habitat` first).
# habitat.get_config(somgen.habitat.example_config()) composes it; override e.g.
#   habitat.dataset.split=test habitat.dataset.data_path=my/{split}.json.gz

defaults:
  - /habitat: habitat_config_base
  - /habitat/task: spot_the_difference
  - /habitat/dataset/spot_the_difference: mp3d
  - /habitat/simulator/sensor_setups@habitat.simulator.agents.main_agent: rgbd_agent
  - _self_

habitat:
  environment:
    max_episode_steps: 1000
  simulator:
    agents:
      main_agent:
        sim_sensors:
          rgb_sensor:
            width: 128
            height: 128
            hfov: 90
          depth_sensor:
            width: 128
            height: 128
            hfov: 90
