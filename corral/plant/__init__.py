"""The plant: the vehicles' physics and the loop's clock. The :class:`~corral.plant.plants.Plant`
protocol and :func:`~corral.plant.plants.make_plant` (:mod:`corral.plant.plants`), MuJoCo's world
built with MjSpec (:mod:`corral.plant.model`, :mod:`corral.plant.mujoco_plant`) and the ideal
model (1) (:mod:`corral.plant.ideal`), the rotor mixer and onboard controller, the clock and
watchdog (:mod:`corral.plant.clock`, pure), and the Zenoh process (:mod:`corral.plant.process`,
``corral plant``). The vehicle model: corral/plant/README.md.
"""
