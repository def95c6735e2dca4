//! `RenderContext`: the one shared wgpu device/queue, plus GPU resources cached by the
//! identity of the immutable data they were made from (a volume is uploaded once, however
//! often its colour map changes).

use std::collections::HashMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, Weak};

use crate::data::{Mesh, ScalarField, TransferFunction, VoxelType};

/// Counters of GPU uploads, for tests and reports ("does a colour change re-upload?").
#[derive(Debug, Default)]
pub struct GpuStats {
    pub volume_uploads: AtomicU64,
    pub lut_uploads: AtomicU64,
    pub mesh_uploads: AtomicU64,
    /// Fields uploaded as three 2D-slice stacks (2D-texture slicing).
    pub stack_uploads: AtomicU64,
    pub frames: AtomicU64,
    /// High-resolution (4096-entry) transfer-function tables of the raycaster.
    pub volume_tf_uploads: AtomicU64,
    /// Pre-integration tables, one per (transfer function, step).
    pub preint_uploads: AtomicU64,
    /// Opacity-corrected transfer-function tables, one per (transfer function, step).
    pub corrected_tf_uploads: AtomicU64,
    /// Min–max block grids, one per field.
    pub minmax_builds: AtomicU64,
    /// Classified skip grids, one per (field, transfer function).
    pub skip_uploads: AtomicU64,
}

/// Snapshot of [`GpuStats`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct GpuCounts {
    pub volume_uploads: u64,
    pub lut_uploads: u64,
    pub mesh_uploads: u64,
    pub stack_uploads: u64,
    pub frames: u64,
    pub volume_tf_uploads: u64,
    pub preint_uploads: u64,
    pub corrected_tf_uploads: u64,
    pub minmax_builds: u64,
    pub skip_uploads: u64,
}

/// Optional device features voxflow asks for where the adapter has them: blending into
/// Rgba32Float targets (texture slicing) and linear filtering of f32 textures (the
/// raycaster's `Filtering::Hardware`).
pub const OPTIONAL_FEATURES: wgpu::Features =
    wgpu::Features::FLOAT32_BLENDABLE.union(wgpu::Features::FLOAT32_FILTERABLE);

/// A field uploaded as a 3D texture in its stored type.
pub struct VolumeTexture {
    pub texture: wgpu::Texture,
    pub view: wgpu::TextureView,
    pub voxel_type: VoxelType,
}

/// A transfer function's LUT as a 256×1 RGBA32F texture.
pub struct LutTexture {
    pub view: wgpu::TextureView,
}

/// A small table or grid texture derived from data (transfer-function tables, skip grids).
pub struct TableTexture {
    pub texture: wgpu::Texture,
    pub view: wgpu::TextureView,
}

/// A field's skip grid under a transfer function on the GPU, with how many of its blocks
/// the raycaster skips.
pub struct SkipGrid {
    pub table: TableTexture,
    /// Blocks in the grid.
    pub blocks: usize,
    /// Blocks the transfer function makes fully transparent (skipped by every ray).
    pub empty: usize,
}

/// A mesh's vertex and index buffers.
pub struct MeshBuffers {
    pub vertices: wgpu::Buffer,
    pub indices: wgpu::Buffer,
    pub index_count: u32,
}

/// A cache keyed by the address of an `Arc`'d value, holding a `Weak` to detect reuse of the
/// address after the value died.
struct IdentityCache<T, R> {
    map: HashMap<usize, (Weak<T>, Arc<R>)>,
}

impl<T, R> Default for IdentityCache<T, R> {
    fn default() -> Self {
        IdentityCache {
            map: HashMap::new(),
        }
    }
}

impl<T, R> IdentityCache<T, R> {
    fn get_or_try(
        &mut self,
        value: &Arc<T>,
        make: impl FnOnce() -> Result<R, String>,
    ) -> Result<Arc<R>, String> {
        self.map.retain(|_, (w, _)| w.strong_count() > 0);
        let key = Arc::as_ptr(value) as *const u8 as usize;
        if let Some((w, r)) = self.map.get(&key) {
            if w.upgrade().is_some_and(|v| Arc::ptr_eq(&v, value)) {
                return Ok(r.clone());
            }
        }
        let r = Arc::new(make()?);
        self.map.insert(key, (Arc::downgrade(value), r.clone()));
        Ok(r)
    }
}

/// The shared GPU device and its caches. Renderers take `&RenderContext`; they know
/// nothing of the GUI.
pub struct RenderContext {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub adapter_info: wgpu::AdapterInfo,
    pub limits: wgpu::Limits,
    pub stats: GpuStats,
    volumes: Mutex<IdentityCache<ScalarField, VolumeTexture>>,
    /// f32 copies of integer fields for hardware filtering.
    volumes_f32: Mutex<IdentityCache<ScalarField, VolumeTexture>>,
    linear_sampler: std::sync::OnceLock<wgpu::Sampler>,
    luts: Mutex<IdentityCache<TransferFunction, LutTexture>>,
    meshes: Mutex<IdentityCache<Mesh, MeshBuffers>>,
    volume_tfs: Mutex<IdentityCache<TransferFunction, TableTexture>>,
    minmax: Mutex<IdentityCache<ScalarField, super::skipping::MinMaxGrid>>,
    #[allow(clippy::type_complexity)]
    preints: Mutex<HashMap<(usize, u64), (Weak<TransferFunction>, Arc<TableTexture>)>>,
    #[allow(clippy::type_complexity)]
    corrected_tfs: Mutex<HashMap<(usize, u64), (Weak<TransferFunction>, Arc<TableTexture>)>>,
    #[allow(clippy::type_complexity)]
    skips:
        Mutex<HashMap<(usize, usize), (Weak<ScalarField>, Weak<TransferFunction>, Arc<SkipGrid>)>>,
    dummies: Mutex<Option<Arc<(TableTexture, TableTexture)>>>,
    stacks: Mutex<IdentityCache<ScalarField, super::slicing::StackTextures>>,
    pub(crate) pipelines: super::pipelines::Pipelines,
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    // A panic while holding a cache lock leaves only a cache behind: keep using it.
    m.lock().unwrap_or_else(|e| e.into_inner())
}

impl RenderContext {
    /// Creates a headless context on any adapter (hardware first, then software such as
    /// lavapipe/llvmpipe). Honours `WGPU_BACKEND` / `WGPU_ADAPTER_NAME` through wgpu's
    /// environment options.
    pub fn headless() -> Result<Self, String> {
        let instance =
            wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
        let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::HighPerformance,
            force_fallback_adapter: false,
            compatible_surface: None,
            apply_limit_buckets: false,
        }))
        .map_err(|e| {
            format!(
                "no GPU adapter found ({e}). Install a Vulkan driver (e.g. `apt-get install \
                 mesa-vulkan-drivers` for the lavapipe software GPU) or an OpenGL/EGL one"
            )
        })?;
        Self::from_adapter(&adapter)
    }

    /// Creates the device on a given adapter, asking for the adapter's own limits.
    pub fn from_adapter(adapter: &wgpu::Adapter) -> Result<Self, String> {
        let limits = adapter.limits();
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("voxflow"),
            required_features: adapter.features() & OPTIONAL_FEATURES,
            required_limits: limits.clone(),
            experimental_features: wgpu::ExperimentalFeatures::disabled(),
            memory_hints: wgpu::MemoryHints::Performance,
            trace: wgpu::Trace::Off,
        }))
        .map_err(|e| format!("could not open the GPU device: {e}"))?;
        Ok(Self::from_device(device, queue, adapter.get_info(), limits))
    }

    /// Wraps an existing device (eframe's, in the GUI).
    pub fn from_device(
        device: wgpu::Device,
        queue: wgpu::Queue,
        adapter_info: wgpu::AdapterInfo,
        limits: wgpu::Limits,
    ) -> Self {
        // wgpu's default handler panics on an error outside an error scope; every operation
        // of ours runs inside `guarded`, so anything left is reported, not fatal.
        device.on_uncaptured_error(std::sync::Arc::new(|e: wgpu::Error| {
            eprintln!("voxflow: GPU error outside an error scope: {e}");
        }));
        RenderContext {
            pipelines: super::pipelines::Pipelines::default(),
            device,
            queue,
            adapter_info,
            limits,
            stats: GpuStats::default(),
            volumes: Mutex::default(),
            volumes_f32: Mutex::default(),
            linear_sampler: std::sync::OnceLock::new(),
            luts: Mutex::default(),
            meshes: Mutex::default(),
            volume_tfs: Mutex::default(),
            minmax: Mutex::default(),
            preints: Mutex::default(),
            corrected_tfs: Mutex::default(),
            skips: Mutex::default(),
            dummies: Mutex::default(),
            stacks: Mutex::default(),
        }
    }

    /// Runs `f` with the device's validation and out-of-memory errors captured, so a failed
    /// allocation or an invalid resource becomes an `Err` naming `what` instead of a panic.
    pub fn guarded<T>(
        &self,
        what: &str,
        f: impl FnOnce() -> Result<T, String>,
    ) -> Result<T, String> {
        let oom = self.device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let validation = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let out = f();
        let v = pollster::block_on(validation.pop());
        let o = pollster::block_on(oom.pop());
        match v.or(o) {
            Some(e) => Err(format!(
                "{what} failed on the GPU ({}): {e}",
                self.describe()
            )),
            None => out,
        }
    }

    /// One line naming the adapter and backend.
    pub fn describe(&self) -> String {
        format!(
            "{} ({:?}, {:?})",
            self.adapter_info.name, self.adapter_info.backend, self.adapter_info.device_type
        )
    }

    pub fn counts(&self) -> GpuCounts {
        let s = &self.stats;
        GpuCounts {
            volume_uploads: s.volume_uploads.load(Ordering::Relaxed),
            lut_uploads: s.lut_uploads.load(Ordering::Relaxed),
            mesh_uploads: s.mesh_uploads.load(Ordering::Relaxed),
            stack_uploads: s.stack_uploads.load(Ordering::Relaxed),
            frames: s.frames.load(Ordering::Relaxed),
            volume_tf_uploads: s.volume_tf_uploads.load(Ordering::Relaxed),
            preint_uploads: s.preint_uploads.load(Ordering::Relaxed),
            corrected_tf_uploads: s.corrected_tf_uploads.load(Ordering::Relaxed),
            minmax_builds: s.minmax_builds.load(Ordering::Relaxed),
            skip_uploads: s.skip_uploads.load(Ordering::Relaxed),
        }
    }

    /// Checks that a field fits this device's 3D-texture limit.
    pub fn check_volume_fits(&self, dims: [usize; 3]) -> Result<(), String> {
        let max = self.limits.max_texture_dimension_3d as usize;
        if dims.iter().any(|&d| d > max) {
            return Err(format!(
                "field of {}×{}×{} voxels exceeds this GPU's 3D-texture limit of {max} per \
                 side ({}); resample or crop it first (bricking is not implemented yet)",
                dims[0],
                dims[1],
                dims[2],
                self.describe()
            ));
        }
        Ok(())
    }

    /// Whether this device filters f32 textures (`Filtering::Hardware` is available).
    pub fn filters_f32(&self) -> bool {
        self.device
            .features()
            .contains(wgpu::Features::FLOAT32_FILTERABLE)
    }

    /// The linear, clamp-to-edge sampler of hardware filtering.
    pub fn linear_sampler(&self) -> &wgpu::Sampler {
        self.linear_sampler.get_or_init(|| {
            self.device.create_sampler(&wgpu::SamplerDescriptor {
                label: Some("linear clamp"),
                address_mode_u: wgpu::AddressMode::ClampToEdge,
                address_mode_v: wgpu::AddressMode::ClampToEdge,
                address_mode_w: wgpu::AddressMode::ClampToEdge,
                mag_filter: wgpu::FilterMode::Linear,
                min_filter: wgpu::FilterMode::Linear,
                mipmap_filter: wgpu::MipmapFilterMode::Nearest,
                ..Default::default()
            })
        })
    }

    /// The field as a 3D texture in its stored type, uploaded once per field.
    pub fn volume_texture(&self, field: &Arc<ScalarField>) -> Result<Arc<VolumeTexture>, String> {
        lock(&self.volumes).get_or_try(field, || self.upload_volume(field, false))
    }

    /// The field as an R32Float 3D texture (for the texture unit's filtering): the stored
    /// texture itself for f32 fields, an f32 copy (exact for 8- and 16-bit integers) of any
    /// other, uploaded once per field.
    pub fn volume_texture_f32(
        &self,
        field: &Arc<ScalarField>,
    ) -> Result<Arc<VolumeTexture>, String> {
        if field.voxel_type() == VoxelType::F32 {
            return self.volume_texture(field);
        }
        lock(&self.volumes_f32).get_or_try(field, || self.upload_volume(field, true))
    }

    fn upload_volume(&self, field: &ScalarField, as_f32: bool) -> Result<VolumeTexture, String> {
        self.guarded("uploading the volume", || {
            let dims = field.dims();
            self.check_volume_fits(dims)?;
            let vt = if as_f32 {
                VoxelType::F32
            } else {
                field.voxel_type()
            };
            let converted: Vec<f32>;
            let bytes: &[u8] = if as_f32 && field.voxel_type() != VoxelType::F32 {
                let n = dims[0] * dims[1] * dims[2];
                converted = (0..n).map(|i| field.voxels().get_f64(i) as f32).collect();
                bytemuck::cast_slice(&converted)
            } else {
                field.voxels().as_bytes()
            };
            let format = match vt {
                VoxelType::U8 => wgpu::TextureFormat::R8Uint,
                VoxelType::U16 => wgpu::TextureFormat::R16Uint,
                VoxelType::I16 => wgpu::TextureFormat::R16Sint,
                VoxelType::F32 => wgpu::TextureFormat::R32Float,
            };
            let size = wgpu::Extent3d {
                width: dims[0] as u32,
                height: dims[1] as u32,
                depth_or_array_layers: dims[2] as u32,
            };
            let texture = self.device.create_texture(&wgpu::TextureDescriptor {
                label: Some("volume"),
                size,
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D3,
                format,
                usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
                view_formats: &[],
            });
            let row = (dims[0] * vt.size()) as u32;
            self.queue.write_texture(
                wgpu::TexelCopyTextureInfo {
                    texture: &texture,
                    mip_level: 0,
                    origin: wgpu::Origin3d::ZERO,
                    aspect: wgpu::TextureAspect::All,
                },
                bytes,
                wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(row),
                    rows_per_image: Some(dims[1] as u32),
                },
                size,
            );
            self.stats.volume_uploads.fetch_add(1, Ordering::Relaxed);
            let view = texture.create_view(&wgpu::TextureViewDescriptor::default());
            Ok(VolumeTexture {
                texture,
                view,
                voxel_type: vt,
            })
        })
    }

    /// The field as three object-aligned stacks of 2D slices (2D-texture slicing), uploaded
    /// once per field.
    pub fn stack_textures(
        &self,
        field: &Arc<ScalarField>,
    ) -> Result<Arc<super::slicing::StackTextures>, String> {
        lock(&self.stacks).get_or_try(field, || {
            self.guarded("uploading the slice stacks", || {
                let stacks = super::slicing::upload_stacks(self, field)?;
                self.stats.stack_uploads.fetch_add(1, Ordering::Relaxed);
                Ok(stacks)
            })
        })
    }

    /// A transfer function's LUT texture, uploaded once per transfer function.
    pub fn lut_texture(&self, tf: &Arc<TransferFunction>) -> Result<Arc<LutTexture>, String> {
        lock(&self.luts).get_or_try(tf, || {
            let lut = tf.lut();
            let size = wgpu::Extent3d {
                width: lut.len() as u32,
                height: 1,
                depth_or_array_layers: 1,
            };
            let texture = self.device.create_texture(&wgpu::TextureDescriptor {
                label: Some("lut"),
                size,
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format: wgpu::TextureFormat::Rgba32Float,
                usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
                view_formats: &[],
            });
            self.queue.write_texture(
                wgpu::TexelCopyTextureInfo {
                    texture: &texture,
                    mip_level: 0,
                    origin: wgpu::Origin3d::ZERO,
                    aspect: wgpu::TextureAspect::All,
                },
                bytemuck::cast_slice(lut),
                wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(lut.len() as u32 * 16),
                    rows_per_image: Some(1),
                },
                size,
            );
            self.stats.lut_uploads.fetch_add(1, Ordering::Relaxed);
            Ok(LutTexture {
                view: texture.create_view(&wgpu::TextureViewDescriptor::default()),
            })
        })
    }

    /// A mesh's GPU buffers (position, normal, scalar interleaved), uploaded once per mesh.
    pub fn mesh_buffers(&self, mesh: &Arc<Mesh>) -> Result<Arc<MeshBuffers>, String> {
        use wgpu::util::DeviceExt;
        lock(&self.meshes).get_or_try(mesh, || {
            self.guarded("uploading the mesh", || {
                mesh.validate()?;
                let n = mesh.positions.len();
                let mut verts: Vec<f32> = Vec::with_capacity(n * 8);
                for i in 0..n {
                    let p = mesh.positions[i];
                    let nrm = mesh.normals.get(i).copied().unwrap_or([0.0, 0.0, 0.0]);
                    let s = mesh.scalars.as_ref().map_or(0.0, |s| s[i]);
                    verts.extend_from_slice(&[p[0], p[1], p[2], nrm[0], nrm[1], nrm[2], s, 0.0]);
                }
                let max = self.limits.max_buffer_size as usize;
                if verts.len() * 4 > max || mesh.indices.len() * 4 > max {
                    return Err(format!(
                        "mesh of {} vertices / {} triangles exceeds this GPU's buffer limit",
                        n,
                        mesh.triangle_count()
                    ));
                }
                // wgpu rejects zero-sized buffers in some backends; pad empty meshes.
                if verts.is_empty() {
                    verts.resize(8, 0.0);
                }
                let mut idx = mesh.indices.clone();
                if idx.is_empty() {
                    idx.resize(3, 0);
                }
                let vertices = self
                    .device
                    .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                        label: Some("mesh vertices"),
                        contents: bytemuck::cast_slice(&verts),
                        usage: wgpu::BufferUsages::VERTEX,
                    });
                let indices = self
                    .device
                    .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                        label: Some("mesh indices"),
                        contents: bytemuck::cast_slice(&idx),
                        usage: wgpu::BufferUsages::INDEX,
                    });
                self.stats.mesh_uploads.fetch_add(1, Ordering::Relaxed);
                Ok(MeshBuffers {
                    vertices,
                    indices,
                    index_count: mesh.indices.len() as u32,
                })
            })
        })
    }

    /// Uploads a small table: `width × height` RGBA32F, or `dims` R8Uint in 3D.
    fn table_texture(
        &self,
        label: &str,
        size: wgpu::Extent3d,
        dimension: wgpu::TextureDimension,
        format: wgpu::TextureFormat,
        bytes: &[u8],
        texel: u32,
    ) -> TableTexture {
        let texture = self.device.create_texture(&wgpu::TextureDescriptor {
            label: Some(label),
            size,
            mip_level_count: 1,
            sample_count: 1,
            dimension,
            format,
            usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
            view_formats: &[],
        });
        self.queue.write_texture(
            wgpu::TexelCopyTextureInfo {
                texture: &texture,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            bytes,
            wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(size.width * texel),
                rows_per_image: Some(size.height),
            },
            size,
        );
        let view = texture.create_view(&wgpu::TextureViewDescriptor::default());
        TableTexture { texture, view }
    }

    fn rgba_table(&self, label: &str, data: &[[f32; 4]], width: u32, height: u32) -> TableTexture {
        self.table_texture(
            label,
            wgpu::Extent3d {
                width,
                height,
                depth_or_array_layers: 1,
            },
            wgpu::TextureDimension::D2,
            wgpu::TextureFormat::Rgba32Float,
            bytemuck::cast_slice(data),
            16,
        )
    }

    /// The raycaster's transfer-function table ([`VOLUME_TF_SIZE`] entries baked from the
    /// exact control points), uploaded once per transfer function.
    pub fn volume_tf_texture(
        &self,
        tf: &Arc<TransferFunction>,
    ) -> Result<Arc<TableTexture>, String> {
        lock(&self.volume_tfs).get_or_try(tf, || {
            // A downlevel device may cap 2D textures below 4096 texels.
            let n = VOLUME_TF_SIZE.min(self.limits.max_texture_dimension_2d as usize);
            let t = tf.bake(n);
            self.stats.volume_tf_uploads.fetch_add(1, Ordering::Relaxed);
            Ok(self.rgba_table("volume tf", &t, t.len() as u32, 1))
        })
    }

    /// The pre-integration table for segments of world length `delta`, built once per
    /// (transfer function, step).
    pub fn preint_texture(
        &self,
        tf: &Arc<TransferFunction>,
        delta: f64,
    ) -> Result<Arc<TableTexture>, String> {
        let mut map = lock(&self.preints);
        map.retain(|_, (w, _)| w.strong_count() > 0);
        let key = (Arc::as_ptr(tf) as *const u8 as usize, delta.to_bits());
        if let Some((w, t)) = map.get(&key) {
            if w.upgrade().is_some_and(|v| Arc::ptr_eq(&v, tf)) {
                return Ok(t.clone());
            }
        }
        let n = super::preintegrate::PREINT_SIZE;
        let table = super::preintegrate::preintegrate(tf, n, delta);
        let t = Arc::new(self.rgba_table("preint", &table, n as u32, n as u32));
        self.stats.preint_uploads.fetch_add(1, Ordering::Relaxed);
        map.insert(key, (Arc::downgrade(tf), t.clone()));
        Ok(t)
    }

    /// The raycaster's transfer-function table with each entry's opacity corrected (in f64)
    /// for segments of world length `delta`: 1 − (1 − α)^(δ/unit length) (Engel et al.,
    /// Real-Time Volume Graphics, eq. 1.12), built once per (transfer function, step), so a
    /// fixed-step post-classified ray pays one table lookup per sample and no log/exp.
    pub fn corrected_tf_texture(
        &self,
        tf: &Arc<TransferFunction>,
        delta: f64,
    ) -> Result<Arc<TableTexture>, String> {
        let mut map = lock(&self.corrected_tfs);
        map.retain(|_, (w, _)| w.strong_count() > 0);
        let key = (Arc::as_ptr(tf) as *const u8 as usize, delta.to_bits());
        if let Some((w, t)) = map.get(&key) {
            if w.upgrade().is_some_and(|v| Arc::ptr_eq(&v, tf)) {
                return Ok(t.clone());
            }
        }
        let n = VOLUME_TF_SIZE.min(self.limits.max_texture_dimension_2d as usize);
        let table = corrected_table(&tf.bake(n), delta / tf.unit_length());
        let t = Arc::new(self.rgba_table("corrected tf", &table, table.len() as u32, 1));
        self.stats
            .corrected_tf_uploads
            .fetch_add(1, Ordering::Relaxed);
        map.insert(key, (Arc::downgrade(tf), t.clone()));
        Ok(t)
    }

    /// The field's min–max block grid, built once per field.
    pub fn min_max_grid(
        &self,
        field: &Arc<ScalarField>,
    ) -> Result<Arc<super::skipping::MinMaxGrid>, String> {
        lock(&self.minmax).get_or_try(field, || {
            self.stats.minmax_builds.fetch_add(1, Ordering::Relaxed);
            Ok(super::skipping::min_max_grid(field))
        })
    }

    /// The skip grid (1 = block fully transparent) of a field under a transfer function,
    /// uploaded once per (field, transfer function); never rebuilt on a camera move.
    pub fn skip_texture(
        &self,
        field: &Arc<ScalarField>,
        tf: &Arc<TransferFunction>,
    ) -> Result<Arc<SkipGrid>, String> {
        let grid = self.min_max_grid(field)?;
        let mut map = lock(&self.skips);
        map.retain(|_, (f, t, _)| f.strong_count() > 0 && t.strong_count() > 0);
        let key = (
            Arc::as_ptr(field) as *const u8 as usize,
            Arc::as_ptr(tf) as *const u8 as usize,
        );
        if let Some((f, t, tex)) = map.get(&key) {
            let same_f = f.upgrade().is_some_and(|v| Arc::ptr_eq(&v, field));
            let same_t = t.upgrade().is_some_and(|v| Arc::ptr_eq(&v, tf));
            if same_f && same_t {
                return Ok(tex.clone());
            }
        }
        let cls = super::skipping::classify(&grid, tf);
        let b = grid.blocks;
        let empty = cls.iter().filter(|&&c| c == 1).count();
        let table = self.table_texture(
            "skip grid",
            wgpu::Extent3d {
                width: b[0] as u32,
                height: b[1] as u32,
                depth_or_array_layers: b[2] as u32,
            },
            wgpu::TextureDimension::D3,
            wgpu::TextureFormat::R8Uint,
            &cls,
            1,
        );
        let tex = Arc::new(SkipGrid {
            table,
            blocks: cls.len(),
            empty,
        });
        self.stats.skip_uploads.fetch_add(1, Ordering::Relaxed);
        map.insert(
            key,
            (Arc::downgrade(field), Arc::downgrade(tf), tex.clone()),
        );
        Ok(tex)
    }

    /// 2×2 RGBA32F and 1³ R8Uint stand-ins bound when a volume uses no pre-integration
    /// table or skip grid.
    pub(crate) fn dummy_tables(&self) -> Arc<(TableTexture, TableTexture)> {
        let mut d = lock(&self.dummies);
        if let Some(t) = d.as_ref() {
            return t.clone();
        }
        let rgba = self.rgba_table("dummy table", &[[0.0; 4]; 4], 2, 2);
        let grid = self.table_texture(
            "dummy grid",
            wgpu::Extent3d {
                width: 1,
                height: 1,
                depth_or_array_layers: 1,
            },
            wgpu::TextureDimension::D3,
            wgpu::TextureFormat::R8Uint,
            &[0],
            1,
        );
        let t = Arc::new((rgba, grid));
        *d = Some(t.clone());
        t
    }
}

/// Entries of the raycaster's transfer-function table.
pub const VOLUME_TF_SIZE: usize = 4096;

/// A baked table with each opacity α (per unit length) replaced by the opacity of a segment of
/// `units` unit lengths, 1 − (1 − α)^units, in f64 (α ≥ 1 stays opaque, α ≤ 0 transparent).
pub fn corrected_table(table: &[[f32; 4]], units: f64) -> Vec<[f32; 4]> {
    table
        .iter()
        .map(|&[r, g, b, a]| {
            let a = f64::from(a);
            let c = if a >= 1.0 {
                if units > 0.0 {
                    1.0
                } else {
                    0.0
                }
            } else if a <= 0.0 {
                0.0
            } else {
                1.0 - (1.0 - a).powf(units.max(0.0))
            };
            [r, g, b, c as f32]
        })
        .collect()
}
