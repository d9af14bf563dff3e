FROM python:3.11-slim
WORKDIR /app
COPY . /app
RUN pip install --no-cache-dir -c constraints.txt -e .
ENV ROADLAB_DATA_DIR=/var/lib/roadlab
EXPOSE 8000
CMD ["roadlab", "serve", "--host", "0.0.0.0", "--port", "8000"]
