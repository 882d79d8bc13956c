"""Settings of the Multigenre Clouds render engine (``scene.multigenre_render``) and per-volume options."""
import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, FloatVectorProperty, PointerProperty


class MULTIGENRE_PG_render(bpy.types.PropertyGroup):
    mode: EnumProperty(name="Mode", default="FULL", description="The paper's full or simplified mode", items=[
        ("FULL", "Full", "Cloud transmittance on the atmosphere's sun rays too: clouds shadow the air"),
        ("SIMPLIFIED", "Simplified", "The atmosphere's sun rays ignore clouds; cloud work is skipped where "
                                     "sigma is 0 (faster)")])
    scattering: EnumProperty(name="Scattering", default="MULTIPLE", description="How the clouds are lit",
                             items=[
        ("MULTIPLE", "Multiple", "Light scattered many times inside the clouds, the sky's and the ground's light "
                                 "through them (a photon light solve per frame)"),
        ("PAPER", "Paper", "The paper's model: single scattering of the sun plus mu * A")])
    curvature: EnumProperty(name="Curvature", default="AUTO", description="Whether the clouds follow the "
                            "planet's curvature (this engine only: Cycles renders the Volume objects flat)", items=[
        ("AUTO", "Auto", "On for skies with levels of detail, and where the ground falls more than a voxel below "
                         "the flat frame at the clouds' far corners"),
        ("ON", "On", "The clouds follow the curved ground, down below the horizon far away"),
        ("OFF", "Off", "The clouds stay in the flat frame they were baked in")])
    quality: EnumProperty(name="Quality", default="DEFAULT", description="Steps, shadows and light-solve "
                          "photons: time against error (README: Render benchmark)", items=[
        ("DRAFT", "Draft", "Coarse steps and a coarse shadow volume"),
        ("DEFAULT", "Default", "About 1 % from the reference on the mixed sky"),
        ("HIGH", "High", "Finer steps"),
        ("REFERENCE", "Reference", "Tiny steps and exact secondary rays everywhere (slow)")])
    phase: EnumProperty(name="Cloud Phase", default="JENDERSIE_DEON", description="How droplets scatter light "
                        "by angle", items=[
        ("JENDERSIE_DEON", "Mie Fit", "Jendersie and d'Eon 2023 analytic fit of Mie scattering, by droplet size"),
        ("MIE", "Exact Mie", "Tabulated Lorenz-Mie phase function of a cloud droplet distribution"),
        ("HENYEY_GREENSTEIN", "Henyey-Greenstein", ""),
        ("TWO_LOBE_HG", "Two-Lobe HG", ""),
        ("CORNETTE_SHANKS", "Cornette-Shanks", ""),
        ("ISOTROPIC", "Isotropic", "")])
    droplet_diameter: FloatProperty(name="Droplet Diameter (um)", min=5.0, max=50.0, default=20.0,
            description="Cloud droplet diameter of the Mie phase functions: larger droplets scatter more forward")
    g: FloatProperty(name="Anisotropy", min=-0.99, max=0.99, default=0.85,
            description="Mean cosine of the Henyey-Greenstein phase functions (0 isotropic, towards 1 forward)")
    atmosphere: BoolProperty(name="Atmosphere", default=True,
            description="Render the air: Rayleigh and Mie scattering, ozone and the sky colour")
    ambient: BoolProperty(name="Ambient", default=True,
                          description="The sky's light on the clouds: mu * A (Paper), the sky's photons (Multiple)")
    ground: BoolProperty(name="Ground", default=True,
            description="Render the ground (flat, or the terrain) lit by the sun, the sky and the clouds")
    sun_disk: BoolProperty(name="Sun Disk", default=True,
            description="Show the sun's disk where a ray sees it")
    ground_albedo: FloatVectorProperty(name="Ground Albedo", subtype="COLOR", size=3, min=0.0, max=1.0,
                                       default=(0.1, 0.1, 0.1), description="Fraction of light the ground reflects")


class MULTIGENRE_PG_volume(bpy.types.PropertyGroup):
    density_scale: FloatProperty(name="Density Scale", min=0.0, default=1.0,
                                 description="Multiplies the VDB's density grid into sigma in 1/m")


classes = (MULTIGENRE_PG_render, MULTIGENRE_PG_volume)


def register():
    bpy.types.Scene.multigenre_render = PointerProperty(type=MULTIGENRE_PG_render)
    bpy.types.Object.multigenre_volume = PointerProperty(type=MULTIGENRE_PG_volume)


def unregister():
    del bpy.types.Object.multigenre_volume
    del bpy.types.Scene.multigenre_render
