"""The plant: an FMU (FMI 1.0, 2.0 or 3.0 co-simulation) behind one surface (``plant.fmu.FmuPlant``), with its
interface profile (roles, port maps, units) resolved once when the run loads (``plant.interface``,
``plant.units``). ``plant.interface`` and ``plant.units`` import no FMI library, so participants can use the
role names without loading fmpy."""
