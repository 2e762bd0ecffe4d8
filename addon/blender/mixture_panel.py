"""The object panel's Channels and Label Map boxes (drawn by ``panels.draw_object_settings``)."""

__all__ = ["draw_channels", "draw_label_map"]


def draw_channels(layout, settings):
    """The channel list: per channel its visibility, file, component, TF tree and window."""
    channels = settings.mixture.channels
    box = layout.box()
    header = box.row()
    header.label(text="Channels" if channels else "Channels (one: the object's file)", icon="NODE_COMPOSITING")
    header.operator("volray.channel_add", text="", icon="ADD")
    for index, channel in enumerate(channels):
        col = box.column(align=True)
        row = col.row(align=True)
        row.prop(channel, "visible", text="", icon="HIDE_OFF" if channel.visible else "HIDE_ON", emboss=False)
        row.prop(channel, "name", text="")
        row.operator("volray.channel_remove", text="", icon="X").index = index
        col.prop(channel, "source_path", text="File")
        if channel.read_options:
            col.prop(channel, "read_options")  # a VDB grid, another file's layout
        col.prop(channel, "component")
        row = col.row(align=True)
        row.prop(channel, "tf_tree")
        row.operator("volray.channel_tf_load", text="", icon="FILEBROWSER").index = index
        if channel.tf_json and channel.tf_tree is None:
            col.label(text="TF from JSON", icon="CHECKMARK")
        row = col.row(align=True)
        row.prop(channel, "use_window", text="Window")
        sub = row.row(align=True)
        sub.active = channel.use_window
        sub.prop(channel, "window_min")
        sub.prop(channel, "window_max")


def draw_label_map(layout, settings):
    """The label-map switch, its boundary, whether it is drawn over the scalar channels, and the label table."""
    m = settings.mixture
    box = layout.box()
    box.prop(m, "label_map", icon="OUTLINER_OB_POINTCLOUD")
    if not m.label_map:
        return
    if m.channels:
        box.prop(m, "label_channel")
        if len(m.channels) > 1:
            box.prop(m, "label_over_scalar")
    box.prop(m, "label_boundary")
    row = box.row(align=True)
    row.operator("volray.label_table_import", icon="IMPORT")
    row.operator("volray.label_add", text="", icon="ADD")
    if m.label_table_path:
        box.label(text=f"From {m.label_table_path}", icon="FILE_TEXT")
    for index, label in enumerate(m.labels):
        row = box.row(align=True)
        row.prop(label, "visible", text="", icon="HIDE_OFF" if label.visible else "HIDE_ON", emboss=False)
        row.prop(label, "value", text="")
        row.prop(label, "name", text="")
        row.prop(label, "colour", text="")
        row.prop(label, "opacity", text="", slider=True)
        row.operator("volray.label_remove", text="", icon="X").index = index
