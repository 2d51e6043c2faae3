"""Ground truth, independent of the tracers: the mesh reference (marching cubes + Embree), closed
forms, and the golden references.  Imports only `sdfbench.scene` and the shared leaves, never
`sdfbench.trace` or `sdfbench.codegen` (an import test keeps it so)."""
