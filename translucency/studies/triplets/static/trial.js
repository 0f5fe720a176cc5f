// One 2AFC trial: F/ArrowLeft answers "a", J/ArrowRight answers "b" (or click); the form posts once.
// The three images stay hidden until all have decoded; stage.js then sizes and shows them
// together, and the response-time clock starts at the frame that paints them. Answers before that
// are ignored. The next trial's images
// are fetched meanwhile, so they come from the browser's cache.
(function () {
  "use strict";
  var form = document.getElementById("trial-form");
  if (!form) { return; }
  var rt = document.getElementById("rt");
  var stage = document.getElementById("stage");
  var images = Array.prototype.slice.call(form.querySelectorAll("img.stimulus"));
  var shownAt = null;
  var submitted = false;

  function show() {
    TranslucencyStage.show(
      {form: form, stage: stage, images: images, tooSmall: document.getElementById("too-small"),
       native: form.dataset.display === "native"},
      function (frameTime) { if (shownAt === null) { shownAt = frameTime; } }
    );
  }

  Promise.all(images.map(function (img) { return img.decode(); })).then(show, function () {
    document.getElementById("load-error").hidden = false;
    form.dataset.state = "load-error";
  });
  window.addEventListener("resize", function () { if (shownAt !== null || form.dataset.state === "too-small") { show(); } });

  (form.dataset.preload || "").split(" ").filter(Boolean).forEach(function (name) {
    var next = new Image();
    next.src = "/images/" + name;
  });

  form.addEventListener("submit", function (ev) {
    if (submitted || shownAt === null) { ev.preventDefault(); return; }
    submitted = true;
    rt.value = String(Math.round(performance.now() - shownAt));
  });
  function send(choice) {
    if (submitted || shownAt === null) { return; }
    var button = document.getElementById("choice-" + choice);
    button.classList.add("picked");
    if (form.requestSubmit) { form.requestSubmit(button); } else { button.click(); }
  }
  document.addEventListener("keydown", function (ev) {
    if (ev.repeat) { return; }
    var k = ev.key;
    if (k === "f" || k === "F" || k === "ArrowLeft") { ev.preventDefault(); send("a"); }
    else if (k === "j" || k === "J" || k === "ArrowRight") { ev.preventDefault(); send("b"); }
  });
})();
