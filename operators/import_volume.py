"""Importing volume files: the raw / NRRD / MetaImage / OpenVDB / NIfTI / DICOM / TIFF import operators, File >
Import entries and drag-and-drop file handlers.

The operators are thin: they turn their properties into the keyword arguments of
``addon.blender.importer.import_volume_report`` and its errors into ``self.report({'ERROR'}, ...)`` +
``{'CANCELLED'}``. All reading happens before any data-block is made, so a failed import leaves nothing behind.
"""

from pathlib import Path

import bpy
from bpy.props import (
    BoolProperty,
    CollectionProperty,
    EnumProperty,
    FloatVectorProperty,
    IntProperty,
    IntVectorProperty,
    StringProperty,
)
from bpy_extras.io_utils import ImportHelper

from ..addon.blender.properties import frame_mode_property, frame_offset_property
from ..addon.core.choices import BYTE_ORDERS, DTYPES, NONFINITE_FILLS, enum_items

NONFINITE_ITEMS = enum_items(NONFINITE_FILLS)
_DTYPE_ITEMS = (("AUTO", "From File Name", "The voxel type the file name gives (name_256x256x128_uint16.raw)"),
                *enum_items(DTYPES))
_BYTE_ORDER_ITEMS = (("AUTO", "From File Name",
                      "The byte order the file name gives (_be, _le ...), else little endian"),
                     *enum_items(BYTE_ORDERS))
_HEADER_SUFFIXES = (".nhdr", ".nrrd", ".mhd", ".mha")


def _channel_files(op) -> list:
    """The other selected files, as channels of the first (the Files as Channels option)."""
    if not (getattr(op, "files_as_channels", False) and op.files and op.directory):
        return []
    return [str(Path(op.directory) / f.name) for f in op.files if f.name][1:]


def report_all(op, messages):
    """Show an import's messages (``[(level, text)]``) as the operator's reports."""
    for level, text in messages:
        op.report({level}, text)


def _select_only(context, objs):
    for other in context.view_layer.objects.selected:
        other.select_set(False)
    for obj in objs:
        try:
            obj.select_set(True)
            context.view_layer.objects.active = obj
        except (RuntimeError, ValueError):  # linked to a collection this view layer excludes: nothing to select
            pass


class _ImportVolumeBase(ImportHelper):
    """Shared properties and execute() of the VolRay import operators."""

    bl_options = {"REGISTER", "UNDO"}

    files: CollectionProperty(type=bpy.types.OperatorFileListElement, options={"HIDDEN", "SKIP_SAVE"})
    directory: StringProperty(subtype="DIR_PATH", options={"HIDDEN", "SKIP_SAVE"})
    nonfinite: EnumProperty(
        name="NaN/Inf Values",
        description="What replaces NaN and Inf voxels (they are counted and reported either way)",
        items=NONFINITE_ITEMS,
        default="zero",
    )
    use_sequence: BoolProperty(
        name="Sequence",
        description="Treat the file as one frame of a numbered sequence (name_0001 ...), or a 4D NIfTI / TIFF's "
                    "time points as the frames (time point k at frame k + 1): what is drawn follows the scene "
                    "frame, and only that file or time point is read",
        default=False,
    )
    frame_offset: frame_offset_property()
    frame_mode: frame_mode_property()
    use_relative_path: BoolProperty(
        name="Relative Path",
        description="Store the file's path relative to the .blend (only when the .blend is saved)",
        default=True,
    )
    files_as_channels: BoolProperty(
        name="Files as Channels",
        description="Several files selected: one object whose channels they are (same shape, at most 4 in all), "
                    "instead of one object per file",
        default=False,
    )

    def invoke(self, context, event):
        # Drag and drop (FileHandler) sets the path: ask for the options in a popup instead of the browser.
        return self.invoke_popup(context)

    def _paths(self):
        if self.files and self.directory and len(self.files) > 1:
            paths = [str(Path(self.directory) / f.name) for f in self.files if f.name]
            return paths[:1] if getattr(self, "files_as_channels", False) else paths
        return [self.filepath]

    def _read_kwargs(self, path: str) -> dict:
        raise NotImplementedError

    def _import_kwargs(self, path: str) -> dict:
        return dict(nonfinite=self.nonfinite, sequence=self.use_sequence, frame_offset=self.frame_offset,
                    frame_mode=self.frame_mode, relative_path=self.use_relative_path,
                    channel_files=_channel_files(self), **self._read_kwargs(path))

    def execute(self, context):
        from ..addon.blender.import_job import ImportJob

        paths = self._paths()
        if not all(paths):
            self.report({"ERROR"}, "VolRay import: no file given; choose a volume file")
            return {"CANCELLED"}
        job = ImportJob(paths, context.collection, self._import_kwargs)
        if bpy.app.background or context.window is None:  # no event loop: run to the end
            return self._step(context, job, float("inf"))
        self._job = job
        self._timer = context.window_manager.event_timer_add(0.05, window=context.window)
        context.window_manager.progress_begin(0.0, 1.0)
        context.window_manager.modal_handler_add(self)
        return {"RUNNING_MODAL"}

    def modal(self, context, event):
        """Prepare between timer events (progress bar and status text); Esc stops, leaving the scene as it was."""
        if event.type == "ESC":
            self._job.cancel()
            self._end_modal(context)
            self.report({"WARNING"}, "VolRay import cancelled: nothing was imported")
            return {"CANCELLED"}
        if event.type != "TIMER" or event.time_delta < 0:
            return {"RUNNING_MODAL"}  # the import holds the input until it ends (nothing can change under it)
        outcome = self._step(context, self._job, 0.1)
        if outcome == {"RUNNING_MODAL"}:
            context.window_manager.progress_update(self._job.fraction)
            context.workspace.status_text_set(self._job.text)
        else:
            self._end_modal(context)
        return outcome

    def _end_modal(self, context):
        context.window_manager.event_timer_remove(self._timer)
        context.window_manager.progress_end()
        context.workspace.status_text_set(None)

    def _step(self, context, job, seconds):
        try:
            finished = job.step(seconds)
        except (OSError, ValueError) as exc:  # VolumeReadError is a ValueError; the job removed what it made
            self.report({"ERROR"}, f"VolRay import failed: {exc}")
            return {"CANCELLED"}
        if not finished:
            return {"RUNNING_MODAL"}
        report_all(self, [m for result in job.results for m in result.messages])
        _select_only(context, [result.object for result in job.results])
        return {"FINISHED"}

    def _draw_common(self, layout):
        layout.prop(self, "nonfinite")
        col = layout.column(heading="Time")
        col.prop(self, "use_sequence")
        sub = col.column()
        sub.active = self.use_sequence
        sub.prop(self, "frame_offset")
        sub.prop(self, "frame_mode")
        layout.prop(self, "use_relative_path")
        layout.prop(self, "files_as_channels")


class VOLRAY_OT_import_raw(bpy.types.Operator, _ImportVolumeBase):
    """Import a raw (.raw, .raw.gz), NRRD (.nhdr, .nrrd) or MetaImage (.mhd, .mha) volume as a VolRay box"""

    bl_idname = "volray.import_raw"
    bl_label = "Import Raw / NRRD / MetaImage (VolRay)"
    bl_options = {"REGISTER", "UNDO"}

    filter_glob: StringProperty(default="*.raw;*.raw.gz;*.gz;*.nhdr;*.nrrd;*.mhd;*.mha", options={"HIDDEN"})
    shape: IntVectorProperty(
        name="Dimensions",
        description="Voxel counts x, y, z of a raw file (x fastest in the file); all 0 = from the file name",
        size=3, default=(0, 0, 0), soft_min=1,
    )
    dtype: EnumProperty(name="Voxel Type", description="Type of each voxel of a raw file", items=_DTYPE_ITEMS,
                        default="AUTO")
    byte_order: EnumProperty(name="Byte Order", description="Byte order of multi-byte voxels of a raw file",
                             items=_BYTE_ORDER_ITEMS, default="AUTO")
    header_bytes: IntProperty(
        name="Header Bytes",
        description="Bytes to skip before the voxels of a raw file (of the decompressed stream for .gz)",
        default=0, soft_min=0,
    )
    spacing: FloatVectorProperty(
        name="Spacing",
        description="Voxel size x, y, z in scene units; all 0 = from the file name (1.0x1.0x2.5), else 1",
        size=3, default=(0.0, 0.0, 0.0), soft_min=0.0, precision=4,
    )
    origin: FloatVectorProperty(
        name="Origin",
        description="Position of voxel (0, 0, 0)'s centre in the object's space",
        size=3, default=(0.0, 0.0, 0.0), subtype="TRANSLATION",
    )
    hinted_path: StringProperty(options={"HIDDEN", "SKIP_SAVE"})

    def check(self, context):
        """Show what the selected file's name says (dimensions, type, spacing, byte order) in the side panel."""
        from ..addon.io.raw import parse_raw_filename

        if self.filepath == self.hinted_path:
            return False
        previous = parse_raw_filename(self.hinted_path) if self.hinted_path else None
        hints = parse_raw_filename(self.filepath)
        self.hinted_path = self.filepath

        def untouched(current, auto, old):
            return current == auto or (old is not None and current == old)

        if untouched(tuple(self.shape), (0, 0, 0), previous and previous.shape):
            self.shape = hints.shape or (0, 0, 0)
        if untouched(self.dtype, "AUTO", previous and previous.dtype):
            self.dtype = hints.dtype or "AUTO"
        if untouched(self.byte_order, "AUTO", previous and previous.byte_order):
            self.byte_order = hints.byte_order or "AUTO"
        if untouched(tuple(round(v, 6) for v in self.spacing), (0.0, 0.0, 0.0), previous and previous.spacing):
            self.spacing = hints.spacing or (0.0, 0.0, 0.0)
        return True

    def _read_kwargs(self, path: str) -> dict:
        if path.lower().endswith(_HEADER_SUFFIXES):
            return {}  # the header says everything; the raw fields do not apply
        options = {"header_bytes": self.header_bytes, "origin": tuple(self.origin)}
        if any(tuple(self.shape)):
            options["shape"] = tuple(self.shape)
        if self.dtype != "AUTO":
            options["dtype"] = self.dtype
        if self.byte_order != "AUTO":
            options["byte_order"] = self.byte_order
        if any(tuple(self.spacing)):
            options["spacing"] = tuple(self.spacing)
        return {"raw_options": options}

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = False
        col = layout.column()
        col.active = not self.filepath.lower().endswith(_HEADER_SUFFIXES)
        col.label(text="Raw Layout (headers say it for .nhdr / .mhd)")
        col.prop(self, "shape")
        col.prop(self, "dtype")
        col.prop(self, "byte_order")
        col.prop(self, "header_bytes")
        col.prop(self, "spacing")
        col.prop(self, "origin")
        self._draw_common(layout)


class VOLRAY_OT_import_vdb(bpy.types.Operator, _ImportVolumeBase):
    """Import an OpenVDB file (.vdb) as a Blender Volume object rendered by VolRay"""

    bl_idname = "volray.import_vdb"
    bl_label = "Import OpenVDB (VolRay)"
    bl_options = {"REGISTER", "UNDO"}

    filter_glob: StringProperty(default="*.vdb", options={"HIDDEN"})
    grid: StringProperty(
        name="Grid",
        description="Name of the grid to render; empty = 'density', else the first float grid",
        default="",
    )
    memory_budget_mib: IntProperty(
        name="Memory Budget (MiB)",
        description="Largest dense array the grid's active box may become",
        default=2048, min=1,
    )
    downsample: BoolProperty(
        name="Downsample Over Budget",
        description="Average blocks of voxels (reported) when the dense box exceeds the budget, instead of refusing",
        default=False,
    )
    use_sequence: BoolProperty(
        name="Sequence",
        description="Treat the file as one frame of a numbered sequence (smoke_0001.vdb ...): the file drawn "
                    "follows the scene frame, and only that file is read",
        default=True,
    )

    def _paths(self):
        paths = super()._paths()
        if self.use_sequence and len(paths) > 1:
            return paths[:1]  # several frames of one sequence selected: one object follows them all
        return paths

    channel_grids: StringProperty(
        name="Channel Grids",
        description="Comma-separated grids shown as the channels of one object (same shape, at most 4), the first "
                    "being the object's grid (replaces Grid); empty: one grid",
        default="",
    )

    def _read_kwargs(self, path: str) -> dict:
        grids = [g.strip() for g in self.channel_grids.split(",") if g.strip()]
        return {"grid": (self.grid or None) if not grids else None, "channel_grids": grids,
                "memory_budget_bytes": self.memory_budget_mib * 1024 * 1024, "downsample": self.downsample}

    def execute(self, context):
        if self.use_sequence:
            from ..addon.io.errors import VolumeReadError
            from ..addon.io.sequence import find_sequence

            try:
                self.use_sequence = len(find_sequence(bpy.path.abspath(self.filepath))) > 1
            except VolumeReadError:
                self.use_sequence = False  # no frame number, or no siblings: a single file
        return super().execute(context)

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = False
        layout.prop(self, "grid")
        layout.prop(self, "channel_grids")
        layout.prop(self, "memory_budget_mib")
        layout.prop(self, "downsample")
        self._draw_common(layout)


_SCAN_GLOBS = {"nifti": "*.nii;*.nii.gz;*.hdr", "dicom": "*.dcm;*", "tiff": "*.tif;*.tiff"}
_series_items_kept: dict = {}  # Blender keeps only the strings of enum items Python holds on to


def _series_items(self, context):
    """The DICOM series of the chosen file's folder (UID, description, size), after 'the file's / the largest'."""
    from ..addon.io import dicom, formats

    auto = ("AUTO", "Automatic", "The chosen file's series; for a folder, the largest (the import says which)")
    path = Path(bpy.path.abspath(self.filepath or ""))
    try:
        if formats.volume_format(path) != "dicom":
            return [auto]
        folder = path if path.is_dir() else path.parent
        key = (str(folder), folder.stat().st_mtime_ns)
        if key not in _series_items_kept:
            _series_items_kept.clear()
            _series_items_kept[key] = [auto] + [(s.uid, s.label, s.uid) for s in dicom.list_series(folder)]
        return _series_items_kept[key]
    except (OSError, ValueError):
        return [auto]


class VOLRAY_OT_import_scan(bpy.types.Operator, _ImportVolumeBase):
    """Import a NIfTI (.nii, .nii.gz), DICOM series (a .dcm file or the series' folder) or TIFF stack (.tif, OME-TIFF,
    ImageJ, a folder of numbered 2D TIFFs) as a VolRay box placed by the file's own geometry"""

    bl_idname = "volray.import_scan"
    bl_label = "Import NIfTI / DICOM / TIFF (VolRay)"
    bl_options = {"REGISTER", "UNDO"}

    filter_glob: StringProperty(default="*.nii;*.nii.gz;*.hdr;*.dcm;*.tif;*.tiff", options={"HIDDEN"})
    series: EnumProperty(name="Series", description="DICOM: the series to read (SeriesInstanceUID, description, "
                                                    "number of files)", items=_series_items)
    time_index: IntProperty(name="Time Point", description="NIfTI / TIFF: which time point of a 4D file "
                                                           "(0 = the first); with Sequence, the scene frame "
                                                           "chooses", default=0, min=0)

    def _paths(self):
        from ..addon.io import formats

        paths, folders = [], set()
        for path in super()._paths():
            path = path or self.directory  # no file chosen in a folder: the folder (a DICOM series, TIFF slices)
            if formats.member_is_slice(path):
                if str(Path(path).parent) in folders:
                    continue  # several slices of one folder selected: one volume
                folders.add(str(Path(path).parent))
            paths.append(path)
        return paths

    def _read_kwargs(self, path: str) -> dict:
        from ..addon.io import formats

        try:
            kind = formats.volume_format(bpy.path.abspath(path))
        except ValueError:
            return {}  # the import reports why
        if kind == "dicom":
            return {"series": None if self.series == "AUTO" else self.series}
        return {"time_index": self.time_index} if kind in formats.TIME_FORMATS else {}

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = False
        layout.prop(self, "series")
        layout.prop(self, "time_index")
        self._draw_common(layout)


class VOLRAY_OT_import_volume(bpy.types.Operator, _ImportVolumeBase):
    """Import any volume file VolRay reads, with every setting from the file (a raw file's layout from its name)"""

    bl_idname = "volray.import_volume"
    bl_label = "Import Volume (VolRay)"
    bl_options = {"REGISTER", "UNDO"}

    filter_glob: StringProperty(default="*.nhdr;*.nrrd;*.mhd;*.mha;*.raw;*.raw.gz;*.vdb;*.nii;*.nii.gz;*.dcm;*.tif;"
                                        "*.tiff", options={"HIDDEN"})

    def _read_kwargs(self, path: str) -> dict:
        return {}

    def draw(self, context):
        self._draw_common(self.layout)


class _DropInViewport:
    """File handlers take files dropped on a 3D viewport."""

    @classmethod
    def poll_drop(cls, context):
        return context.area is not None and context.area.type == "VIEW_3D"


class VOLRAY_FH_raw(_DropInViewport, bpy.types.FileHandler):
    bl_idname = "VOLRAY_FH_raw"
    bl_label = "VolRay volume (raw, NRRD, MetaImage)"
    bl_import_operator = "volray.import_raw"
    bl_file_extensions = ".raw;.raw.gz;.nhdr;.nrrd;.mhd;.mha"


class VOLRAY_FH_vdb(_DropInViewport, bpy.types.FileHandler):
    bl_idname = "VOLRAY_FH_vdb"
    bl_label = "VolRay OpenVDB"
    bl_import_operator = "volray.import_vdb"
    bl_file_extensions = ".vdb"


class VOLRAY_FH_scan(_DropInViewport, bpy.types.FileHandler):
    bl_idname = "VOLRAY_FH_scan"
    bl_label = "VolRay NIfTI, DICOM, TIFF"
    bl_import_operator = "volray.import_scan"
    bl_file_extensions = ".nii;.nii.gz;.hdr;.dcm;.tif;.tiff;.ome.tif;.ome.tiff"


_SCAN_MENU = (("nifti", "VolRay NIfTI (.nii, .nii.gz)"), ("dicom", "VolRay DICOM Series (.dcm, folder)"),
              ("tiff", "VolRay TIFF Stack (.tif, OME-TIFF)"))


def _menu_import(self, context):
    self.layout.operator(VOLRAY_OT_import_raw.bl_idname, text="VolRay Volume (.raw, .nhdr, .mhd)")
    self.layout.operator(VOLRAY_OT_import_vdb.bl_idname, text="VolRay OpenVDB (.vdb)")
    for kind, text in _SCAN_MENU:
        self.layout.operator(VOLRAY_OT_import_scan.bl_idname, text=text).filter_glob = _SCAN_GLOBS[kind]


_CLASSES = (VOLRAY_OT_import_raw, VOLRAY_OT_import_vdb, VOLRAY_OT_import_scan, VOLRAY_OT_import_volume,
            VOLRAY_FH_raw, VOLRAY_FH_vdb, VOLRAY_FH_scan)


def register():
    for cls in _CLASSES:
        bpy.utils.register_class(cls)
    bpy.types.TOPBAR_MT_file_import.append(_menu_import)


def unregister():
    bpy.types.TOPBAR_MT_file_import.remove(_menu_import)
    for cls in reversed(_CLASSES):
        bpy.utils.unregister_class(cls)
