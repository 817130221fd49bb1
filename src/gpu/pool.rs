//! A pool of storage buffers keyed by size class, so that transient tensors
//! reuse GPU memory instead of allocating per use.

use std::collections::HashMap;
use std::sync::Mutex;

#[derive(Default)]
pub struct BufferPool {
    free: Mutex<HashMap<u64, Vec<wgpu::Buffer>>>,
    allocated_bytes: Mutex<u64>,
}

/// Size classes are powers of two from 256 bytes, so that a freed buffer
/// serves any later request of the same class.
pub fn size_class(bytes: u64) -> u64 {
    bytes.max(256).next_power_of_two()
}

impl BufferPool {
    pub fn take(&self, device: &wgpu::Device, bytes: u64) -> wgpu::Buffer {
        let class = size_class(bytes);
        if let Some(b) = self
            .free
            .lock()
            .expect("pool poisoned")
            .get_mut(&class)
            .and_then(|v| v.pop())
        {
            return b;
        }
        *self.allocated_bytes.lock().expect("pool poisoned") += class;
        device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("uvo.pool"),
            size: class,
            usage: wgpu::BufferUsages::STORAGE
                | wgpu::BufferUsages::COPY_SRC
                | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        })
    }

    pub fn give_back(&self, buffer: wgpu::Buffer) {
        let class = buffer.size();
        self.free
            .lock()
            .expect("pool poisoned")
            .entry(class)
            .or_default()
            .push(buffer);
    }

    /// Bytes ever allocated through the pool (it never shrinks).
    pub fn allocated_bytes(&self) -> u64 {
        *self.allocated_bytes.lock().expect("pool poisoned")
    }
}
