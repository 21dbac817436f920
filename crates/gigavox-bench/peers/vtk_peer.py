"""VTK peer: vtkFixedPointVolumeRayCastMapper (CPU) or vtkGPUVolumeRayCastMapper (OpenGL; on Mesa that is
llvmpipe, i.e. the CPU too), offscreen, on the suite's volume, camera, size and transfer function.

Matching gigavox: automatic sample-distance adjustment off and a fixed sample distance equal to gigavox's
world step; opacity per unit length: VTK's scalar opacity unit distance is set to the step and each
opacity point is 1 - exp(-extinction * step), so a VTK sample has gigavox's segment opacity; trilinear
interpolation; shading on with gigavox's Phong constants and VTK's headlight. First frame: from the raw
file on disk to the first image in a fresh pipeline and window; warm: the same pipeline, the camera
orbiting by the suite's step per frame.
"""

import math
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import common  # noqa: E402


def extra(p):
    p.add_argument("--mapper", choices=["fixed-point", "gpu"], required=True)


def main():
    a, spec = common.parse_args(extra)
    try:
        import vtk
        from vtk.util import numpy_support
    except ImportError:
        common.absent("vtk")

    step = spec["step"]
    samples = common.scalar_samples(spec)

    def pipeline():
        arr = common.load_volume(spec)
        img = vtk.vtkImageData()
        dx, dy, dz = spec["dims"]
        img.SetDimensions(dx, dy, dz)
        sx, sy, sz = spec["spacing"]
        img.SetSpacing(sx, sy, sz)
        # gigavox: voxel (i,j,k) is centred at (i+1/2)*spacing.
        img.SetOrigin(sx / 2, sy / 2, sz / 2)
        scalars = numpy_support.numpy_to_vtk(arr.ravel(), deep=False, array_type=vtk.VTK_UNSIGNED_SHORT)
        img.GetPointData().SetScalars(scalars)

        colour = vtk.vtkColorTransferFunction()
        opacity = vtk.vtkPiecewiseFunction()
        for s, rgb, sigma in samples:
            colour.AddRGBPoint(s, *rgb)
            opacity.AddPoint(s, 1.0 - math.exp(-sigma * step))
        prop = vtk.vtkVolumeProperty()
        prop.SetColor(colour)
        prop.SetScalarOpacity(opacity)
        prop.SetScalarOpacityUnitDistance(step)
        prop.SetInterpolationTypeToLinear()
        if spec["shading"] == "phong":
            prop.ShadeOn()
            prop.SetAmbient(spec["ambient"])
            prop.SetDiffuse(spec["diffuse"])
            prop.SetSpecular(spec["specular"])
            prop.SetSpecularPower(spec["shininess"])
        else:
            prop.ShadeOff()

        if a.mapper == "gpu":
            mapper = vtk.vtkGPUVolumeRayCastMapper()
            mapper.SetLockSampleDistanceToInputSpacing(0)
        else:
            mapper = vtk.vtkFixedPointVolumeRayCastMapper()
            mapper.SetInteractiveSampleDistance(step)
            mapper.SetImageSampleDistance(1.0)
            mapper.SetMinimumImageSampleDistance(1.0)
            mapper.SetMaximumImageSampleDistance(1.0)
        mapper.SetAutoAdjustSampleDistances(0)
        mapper.SetSampleDistance(step)
        mapper.SetInputData(img)

        volume = vtk.vtkVolume()
        volume.SetMapper(mapper)
        volume.SetProperty(prop)
        ren = vtk.vtkRenderer()
        ren.AddVolume(volume)
        ren.SetBackground(0, 0, 0)
        cam = ren.GetActiveCamera()
        cam.SetPosition(*spec["eye"])
        cam.SetFocalPoint(*spec["target"])
        cam.SetViewUp(*spec["up"])
        cam.SetViewAngle(spec["fov_y_degrees"])
        ren.ResetCameraClippingRange()
        win = vtk.vtkRenderWindow()
        win.SetOffScreenRendering(1)
        win.SetSize(spec["width"], spec["height"])
        win.AddRenderer(ren)
        return win, ren, cam, (img, mapper, volume, prop)

    def render(win, ren):
        ren.ResetCameraClippingRange()
        win.Render()
        win.WaitForCompletion()

    first = []
    keep = None
    for _ in range(spec["runs"]):
        t0 = time.perf_counter()
        win, ren, cam, objects = pipeline()
        render(win, ren)
        first.append((time.perf_counter() - t0) * 1e3)
        if keep is not None:
            keep[0].Finalize()
        keep = (win, ren, cam, objects)
    win, ren, cam, _ = keep

    def save(name):
        grab = vtk.vtkWindowToImageFilter()
        grab.SetInput(win)
        grab.SetInputBufferTypeToRGBA()
        grab.ReadFrontBufferOff()
        grab.Update()
        writer = vtk.vtkPNGWriter()
        writer.SetFileName(os.path.join(spec["dir"], name))
        writer.SetInputConnection(grab.GetOutputPort())
        writer.Write()
        return name

    image = save(a.name + ".png")
    first_camera = vtk.vtkCamera()
    first_camera.DeepCopy(cam)

    warm = []
    for _ in range(spec["runs"]):
        cam.Azimuth(spec["orbit_degrees"])
        t0 = time.perf_counter()
        render(win, ren)
        warm.append((time.perf_counter() - t0) * 1e3)

    # The first view again with 4×4 samples per pixel: the same pipeline at 4× the size.
    cam.DeepCopy(first_camera)
    f = common.SUPERSAMPLE
    win.SetSize(spec["width"] * f, spec["height"] * f)
    render(win, ren)
    reference = save(a.name + "_reference.png")

    mapper_name = type(keep[3][1]).__name__
    gl = ""
    if a.mapper == "gpu":
        caps = win.ReportCapabilities() or ""
        gl = " on " + next((l.split(":", 1)[1].strip() for l in caps.splitlines() if "renderer" in l.lower()), "OpenGL")
    settings = (
        f"{mapper_name}{gl}: AutoAdjustSampleDistances off, SampleDistance {step:.4g} (gigavox's step), "
        f"opacity unit distance = step with opacity 1-exp(-sigma*step), linear interpolation, "
        f"shading {spec['shading']} (ambient {spec['ambient']}, diffuse {spec['diffuse']}, specular "
        f"{spec['specular']}, power {spec['shininess']}, VTK headlight); differs: VTK's own early "
        f"termination and gradient estimator, no level of detail, no empty-space skipping beyond VTK's own"
    )
    common.report(spec, a.name, "VTK " + vtk.vtkVersion.GetVTKVersion(), settings, first, warm, image,
                  reference=reference)


if __name__ == "__main__":
    main()
