"""Occupancy mapping: OctoMap's sensor model and ray semantics on a sparse block grid.

- :mod:`gatsbi_cli.grid.occupancy`: ``OccupancyGrid``, ``SensorModel`` (kernels in the C
  extension ``_cgrid``, or where it was not built the numba ``_kernels``, imported on first
  insert; ``_kernels_mt`` the numba two-thread variant);
- :mod:`gatsbi_cli.grid.mapping`: ``MapConfig``, ``build_map(log, cfg) -> SiteMap``;
- :mod:`gatsbi_cli.grid.octomap_io`: OctoMap ``.bt``/``.ot`` reading (``read_tree``; maps load
  them with ``SiteMap.load``) and writing (``write_bt``, ``write_ot``);
- :mod:`gatsbi_cli.grid.export`: PLY / PCD voxel-centre clouds.

Nothing is imported here, so ``import gatsbi_cli.grid.octomap_io`` stays light.
"""
