"""Add-on preferences, keyed by the extension's package name."""
import bpy

ADDON_ID = __package__


class DEFTNET_AddonPreferences(bpy.types.AddonPreferences):
    bl_idname = ADDON_ID

    threads: bpy.props.IntProperty(
        name="Inference Threads", default=1, min=1, max=64,
        description="onnxruntime intra-op threads used for predictions")

    def draw(self, context):
        self.layout.prop(self, "threads")


def get(context):
    """This add-on's preferences."""
    return context.preferences.addons[ADDON_ID].preferences


classes = (DEFTNET_AddonPreferences,)
register, unregister = bpy.utils.register_classes_factory(classes)
