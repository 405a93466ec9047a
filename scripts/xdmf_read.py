#!/usr/bin/env python3
"""Reads an XDMF file with VTK's vtkXdmfReader (ParaView's XDMF reader) and
prints, one record a line, what VTK made of it at the last time step:

  time T
  block NAME CLASS POINTS CELLS XMIN XMAX YMIN YMAX ZMIN ZMAX
  array NAME point|cell ARRAY COMPONENTS TUPLES
  value NAME point|cell ARRAY INDEX V0 [V1 V2]   (items 0, 1, nx (the second row), the last)
  point NAME INDEX X Y Z                  (every point of a grid of at most 1000 points)

Used by tests/xdmf_vtk.rs; by hand: scripts/xdmf_read.py out/poiseuille/fields.xdmf
"""
import re
import sys

from vtkmodules.vtkCommonDataModel import vtkDataSet
from vtkmodules.vtkIOXdmf2 import vtkXdmfReader


def leaves(obj, name="root"):
    if isinstance(obj, vtkDataSet):
        yield name, obj
        return
    it = obj.NewIterator()
    it.InitTraversal()
    while not it.IsDoneWithTraversal():
        meta = it.GetCurrentMetaData()
        key = meta.Get(obj.NAME()) if meta is not None and meta.Has(obj.NAME()) else f"block{it.GetCurrentFlatIndex()}"
        # VTK names a grid of a temporal collection "fluid[1]": the grid's own name
        yield re.sub(r"\[\d+\]$", "", key), it.GetCurrentDataObject()
        it.GoToNextItem()


def main():
    r = vtkXdmfReader()
    r.SetFileName(sys.argv[1])
    r.UpdateInformation()
    info = r.GetOutputInformation(0)
    from vtkmodules.vtkCommonExecutionModel import vtkStreamingDemandDrivenPipeline as sddp
    times = info.Get(sddp.TIME_STEPS()) if info.Has(sddp.TIME_STEPS()) else None
    if times:
        r.UpdateTimeStep(times[-1])
        print("time", repr(times[-1]))
    else:
        r.Update()
    out = r.GetOutputDataObject(0)
    for name, ds in leaves(out):
        b = ds.GetBounds()
        print("block", name, ds.GetClassName(), ds.GetNumberOfPoints(), ds.GetNumberOfCells(), *(repr(v) for v in b))
        for kind, data in (("point", ds.GetPointData()), ("cell", ds.GetCellData())):
            for k in range(data.GetNumberOfArrays()):
                a = data.GetAbstractArray(k)
                print("array", name, kind, a.GetName(), a.GetNumberOfComponents(), a.GetNumberOfTuples())

        dims = ds.GetDimensions() if hasattr(ds, "GetDimensions") else None
        for kind, data, n, nx in (("point", ds.GetPointData(), ds.GetNumberOfPoints(), dims[0] if dims else 1),
                                  ("cell", ds.GetCellData(), ds.GetNumberOfCells(), max(1, dims[0] - 1) if dims else 1)):
            for k in range(data.GetNumberOfArrays()):
                arr = data.GetArray(k)
                if arr is None or arr.GetNumberOfTuples() == 0:
                    continue
                for idx in sorted({0, 1, min(nx, n - 1), n - 1}):
                    print("value", name, kind, arr.GetName(), idx, *(repr(v) for v in arr.GetTuple(idx)))
        if ds.GetNumberOfPoints() <= 1000:
            for i in range(ds.GetNumberOfPoints()):
                print("point", name, i, *(repr(v) for v in ds.GetPoint(i)))


if __name__ == "__main__":
    main()
