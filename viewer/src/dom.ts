// Looking up the page's elements by id.

/** The element with id `id`; throws if the page lacks it. */
export function $<T extends HTMLElement>(id: string): T {
  const el = document.getElementById(id);
  if (!el) throw new Error(`missing #${id}`);
  return el as T;
}
